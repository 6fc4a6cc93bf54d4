"""The arm's per-episode counters (pure)."""

from __future__ import annotations

from cerebra.sim.arm.counters import NOT_YET, EpisodeCounters


def test_counters_count_each_kind_of_step_and_keep_the_first_success() -> None:
    c = EpisodeCounters()
    c.count(0.05, True, False, False)
    c.count(0.10, False, True, False)
    c.count(0.15, False, False, True)
    c.count(0.20, True, True, True)
    assert (c.steps, c.workspace_violation_steps, c.table_contact_steps) == (4, 2, 2)
    assert c.task_success_time == 0.15


def test_no_success_is_not_yet() -> None:
    c = EpisodeCounters()
    c.count(0.05, True, False, False)
    assert c.task_success_time == NOT_YET == -1.0
