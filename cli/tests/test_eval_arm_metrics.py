"""Scoring of the arm's eval episodes (pure): what counts up to the end of an episode."""

from __future__ import annotations

from cerebra.cli import armmetrics as am
from cerebra.common.arm import ARM


def steps(*marks: str) -> list[am.Step]:
    """One Step per mark, 0.05 s apart from the reset's (t = 0): '.' fine, 'w' outside the box, 't' on the table."""
    return [am.Step(0.0, True)] + [am.Step(round(0.05 * (i + 1), 6), m != "w", ("hand",) if m == "t" else ())
                                   for i, m in enumerate(marks)]


BASE = am.TickCounts(0.0, "", {"clipped": 4}, {"ok": 10, "timeout": 1})


def test_a_success_ends_the_episode_and_later_steps_do_not_count() -> None:
    last = am.TickCounts(0.10, "i", {"clipped": 6, "workspace": 1}, {"ok": 12, "timeout": 2})
    late = am.TickCounts(0.20, "i", {"clipped": 9, "workspace": 5}, {"ok": 15, "timeout": 2})
    r = am.score("lift", 3, "ep", 10.0, 0.15, steps("t", ".", ".", "w", "w"), BASE,
                 am.last_tick_before([late, last], "i", 0.15, 0.05))
    assert r.success and r.outcome == "success" and r.sim_s == 0.15
    assert (r.steps, r.steps_to_success) == (3, 3)
    assert (r.workspace_violation_steps, r.table_contact_steps) == (0, 1)
    assert r.table_contact_links == ["hand"]
    assert r.interventions == {"clipped": 2, "workspace": 1}
    assert (r.brain_requests, r.brain_failures) == (3, {"timeout": 1})


def test_no_success_ends_at_the_time_limit() -> None:
    r = am.score("lift", 0, "ep", 0.2, -1.0, steps("w", "t", "w", ".", "w", "w"), BASE, None)
    assert not r.success and r.outcome == "time limit" and r.steps_to_success is None
    assert (r.steps, r.workspace_violation_steps, r.table_contact_steps) == (4, 2, 1)
    assert r.interventions == {} and r.brain_requests == 0


def test_a_success_after_the_limit_is_not_one() -> None:
    assert am.end_time(10.05, 10.0) == (False, 10.0)
    assert am.end_time(10.0, 10.0) == (True, 10.0)
    assert am.end_time(-1.0, 10.0) == (False, 10.0)


def test_ticks_of_another_instruction_or_after_the_end_are_not_the_last() -> None:
    ticks = [am.TickCounts(0.0, "i"), am.TickCounts(0.05, "i"), am.TickCounts(0.05, "old"), am.TickCounts(0.1, "i")]
    last = am.last_tick_before(ticks, "i", 0.1, 0.05)
    assert last is not None and last.t == 0.05
    assert am.last_tick_before(ticks, "i", 0.0, 0.05) is None


def test_a_counter_that_went_back_adds_nothing() -> None:
    assert am.counter_diff({"clipped": 5, "watchdog": 1}, {"clipped": 2, "watchdog": 3}) == {"watchdog": 2}


def test_workspace_from_the_observation_state() -> None:
    names = list(ARM.state_names)
    inside = [0.0, 0.0, 1.0] + [0.0] * 6
    assert am.eef_in_workspace(names, inside, ARM.workspace)
    assert not am.eef_in_workspace(names, [0.0, -0.5, 1.0] + [0.0] * 6, ARM.workspace)
    assert not am.eef_in_workspace(names, [0.0, 0.0, 0.79] + [0.0] * 6, ARM.workspace)


def test_summary_sums_violations_and_takes_the_median_steps_to_success() -> None:
    a = am.score("lift", 0, "a", 10.0, 1.0, steps(*"." * 20), BASE, None)
    b = am.score("lift", 1, "b", 10.0, 2.0, steps(*"." * 40), BASE, None)
    c = am.score("lift", 2, "c", 0.15, -1.0, steps("w", "t", "w"), BASE, None)
    s = am.summarize([a, b, c])
    assert s["episodes"] == 3 and s["success_rate"] == round(2 / 3, 4)
    assert s["steps_to_success"] == 30
    assert (s["workspace_violations"], s["table_contacts"]) == (2, 1)
