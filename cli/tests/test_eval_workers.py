"""`cerebra eval --workers N`: the episodes spread over N lockstep stacks give the rows one stack gives."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from cerebra.cli.episode import EpisodeTimeoutError
from cerebra.cli.evalbatch import Batch, batch_exit_code, batch_fields, run_episodes
from cerebra.cli.stackclient import StackError
from cerebra.testsupport.cli import expect_exit_2

# Figures that depend on the wall clock or on the process, not on the closed loop.
WALL_KEYS = {"wall_s", "brain_latency_ms_p50", "brain_latency_ms_p95", "status_ticks_missed"}
ROW_WALL_KEYS = {"episode_id", "brain_latency_ms"}


def _eval(tmp: Path, name: str, *args: str) -> dict[str, Any]:
    out = tmp / f"{name}.json"
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.main", "eval", "--backend", "rule", "--scenario", "stage1",
                           "--episodes", "3", "--seed", "4", "--time-limit", "15", "--quiet", "--json", str(out), *args],
                          capture_output=True, text=True, timeout=400, env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    data: dict[str, Any] = json.loads(out.read_text())
    return data


@pytest.mark.slow
def test_two_workers_give_the_rows_of_one(tmp_path: Path) -> None:
    one, two = _eval(tmp_path, "one"), _eval(tmp_path, "two", "--workers", "2")
    assert [e["seed"] for e in two["episodes"]] == [4, 5, 6]
    for a, b in zip(one["episodes"], two["episodes"], strict=True):
        assert {k: v for k, v in a.items() if k not in ROW_WALL_KEYS} == \
            {k: v for k, v in b.items() if k not in ROW_WALL_KEYS}
    assert {k: v for k, v in one["summary"].items() if k not in WALL_KEYS} == \
        {k: v for k, v in two["summary"].items() if k not in WALL_KEYS}


def test_no_workers_or_several_on_one_running_stack_is_refused() -> None:
    expect_exit_2("cerebra", ["eval", "--workers", "0"], must_say=["--workers must be at least 1"])
    expect_exit_2("cerebra", ["eval", "--workers", "2", "--stack", "sim=127.0.0.1:1,cerebellum=127.0.0.1:2"],
                  must_say=["1 with --stack"])


class _Evaluator:
    """Answers each seed after the others have started theirs (a later seed may finish first)."""

    def __init__(self, started: threading.Barrier, fail_seed: int | None = None) -> None:
        self.started, self.fail_seed = started, fail_seed
        self.seeds: list[int] = []

    def run_episode(self, scenario: str, seed: int) -> Any:
        self.seeds.append(seed)
        if seed < 2:
            self.started.wait(timeout=10)
        if seed == self.fail_seed:
            raise StackError(f"episode {scenario}/{seed}: the sim stopped")
        return (scenario, seed)


def test_runs_come_back_in_seed_order_each_seed_run_once() -> None:
    started = threading.Barrier(2)
    evs = [_Evaluator(started), _Evaluator(started)]
    seen: list[int] = []
    runs = run_episodes(evs, "stage1", [0, 1, 2, 3, 4], lambda r, rs: seen.append(len(rs)))  # type: ignore[arg-type]
    assert runs == [("stage1", s) for s in range(5)]
    assert sorted(evs[0].seeds + evs[1].seeds) == [0, 1, 2, 3, 4] and evs[0].seeds and evs[1].seeds
    assert seen == [1, 2, 3, 4, 5]


def test_a_failed_episode_stops_the_hand_out_and_is_raised() -> None:
    started = threading.Barrier(2)
    with pytest.raises(StackError, match="stage1/1"):
        run_episodes([_Evaluator(started, 1), _Evaluator(started, 1)], "stage1", list(range(20)))  # type: ignore[list-item]
    alone = _Evaluator(threading.Barrier(1), fail_seed=1)
    with pytest.raises(StackError, match="stage1/1"):
        run_episodes([alone], "stage1", list(range(20)))  # type: ignore[list-item]
    assert alone.seeds == [0, 1]


class _Slow:
    """Runs out of wall time on the seeds in `slow` (each try), and on `flaky` only the first time."""

    def __init__(self, slow: set[int], flaky: set[int] = frozenset(), interrupt_at: int | None = None) -> None:
        self.slow, self.flaky, self.interrupt_at = slow, set(flaky), interrupt_at
        self.tries: list[int] = []

    def run_episode(self, scenario: str, seed: int) -> Any:
        self.tries.append(seed)
        if seed == self.interrupt_at:
            raise KeyboardInterrupt
        if seed in self.slow or seed in self.flaky:
            self.flaky.discard(seed)
            raise EpisodeTimeoutError(f"episode {scenario}/{seed}: over 120 s of wall time")
        return (scenario, seed)


def test_a_slow_episode_is_run_again_then_counted_incomplete_and_the_rest_still_run() -> None:
    ev, batch = _Slow(slow={2}, flaky={4}), Batch()
    runs = run_episodes([ev], "lift", [0, 1, 2, 3, 4, 5], batch=batch)  # type: ignore[list-item]
    assert runs == [("lift", s) for s in (0, 1, 3, 4, 5)]
    assert ev.tries.count(2) == 2 and ev.tries.count(4) == 2      # each slow one tried twice
    assert [seed for seed, _ in batch.incomplete] == [2] and not batch.interrupted and batch.error is None
    assert batch_fields(batch) == {"incomplete": 1, "incomplete_seeds": [2]} and batch_exit_code(batch) == 1


def test_ctrl_c_keeps_the_finished_episodes() -> None:
    batch = Batch()
    runs = run_episodes([_Slow(set(), interrupt_at=3)], "lift", list(range(10)), batch=batch)  # type: ignore[list-item]
    assert runs == [("lift", s) for s in (0, 1, 2)] and batch.interrupted and batch_exit_code(batch) == 130


def test_a_broken_stack_stops_the_run_but_keeps_what_finished() -> None:
    batch = Batch()
    alone = _Evaluator(threading.Barrier(1), fail_seed=1)
    runs = run_episodes([alone], "stage1", list(range(20)), batch=batch)  # type: ignore[list-item]
    assert runs == [("stage1", 0)] and isinstance(batch.error, StackError)
    assert "stage1/1" in batch_fields(batch)["error"] and batch_exit_code(batch) == 1
