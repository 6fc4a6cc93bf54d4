"""`cerebra send --wait` without processes: following a task to its end, riding out a restart."""

from __future__ import annotations

from typing import Any

import pytest

from cerebra.cli.taskwait import EXIT_TASK_FAILED, TransientError, exit_code, task_line, wait_task


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def task(state: str, **kw: Any) -> dict[str, Any]:
    return {"id": "t1", "state": state, "elapsed_s": 1.25, "feedback": {"distance_m": 0.5}, **kw}


def test_waits_until_the_task_ends_and_reports_each_change() -> None:
    answers = iter([task("accepted"), task("running"), task("running"),
                    task("succeeded", reason="target reached", done_by="brain")])
    seen: list[str] = []
    clock = Clock()
    end = wait_task(lambda: next(answers), lambda t: seen.append(t["state"]), clock=clock, sleep=clock.sleep)
    assert seen == ["accepted", "running", "succeeded"] and exit_code(end) == 0
    assert task_line(end) == "task t1 succeeded, 1.2 s, 0.50 m driven: target reached (brain)"


@pytest.mark.parametrize("state", ["failed", "cancelled", "interrupted"])
def test_every_other_end_is_a_failure_exit(state: str) -> None:
    assert exit_code(task(state)) == EXIT_TASK_FAILED


def test_a_restart_is_waited_out_but_a_long_outage_is_not() -> None:
    clock = Clock()
    down = RuntimeError("503")

    def restarting() -> dict[str, Any]:
        if clock.t < 5:
            raise TransientError(down)
        return task("interrupted", reason="cerebellum restarted while the task ran")

    assert wait_task(restarting, lambda t: None, clock=clock, sleep=clock.sleep)["state"] == "interrupted"

    def gone() -> dict[str, Any]:
        raise TransientError(down)

    with pytest.raises(RuntimeError) as err:
        wait_task(gone, lambda t: None, grace_s=3.0, clock=clock, sleep=clock.sleep)
    assert err.value is down and clock.t > 8
