"""Tasks without processes: the lifecycle state machine, the task book, the state file and the brain's done."""

from __future__ import annotations

import json
import math

from cerebra.cerebellum.brain import task_signal
from cerebra.cerebellum.tasks import (
    ACCEPTED,
    BY_BRAIN,
    BY_EMBODIMENT,
    BY_RESTART,
    BY_TIME_LIMIT,
    CANCELLED,
    FAILED,
    INTERRUPTED,
    RUNNING,
    SUCCEEDED,
    TIME_LIMIT,
    Task,
    TaskBook,
    TickFacts,
    advance,
)
from cerebra.cerebellum.taskstore import TaskStore


def test_first_tick_runs_the_task_and_feedback_accumulates() -> None:
    t = Task("a", "go", accepted_at=100.0)
    assert t.state == ACCEPTED and t.active
    t = advance(t, TickFacts(10.0, 101.0, "brain", (0.0, 0.0), progress="explore"))
    assert (t.state, t.started_at, t.elapsed_s, t.ticks, t.brain_progress) == (RUNNING, 101.0, 0.0, 1, "explore")
    t = advance(t, TickFacts(10.5, 101.5, "hard_avoid", (3.0, 4.0)))
    assert t.elapsed_s == 0.5 and t.distance_m == 5.0 and t.source == "hard_avoid"
    assert t.brain_progress == "explore"   # kept until the brain says something new
    t = advance(t, TickFacts(11.0, 102.0, "brain", (math.nan, 0.0)))   # a NaN pose adds nothing
    assert t.distance_m == 5.0 and t.last_xy == (3.0, 4.0)


def test_the_brains_done_succeeds_and_an_ended_task_stays_ended() -> None:
    t = advance(Task("a", "go"), TickFacts(0.0, 1.0))
    t = advance(t, TickFacts(0.1, 1.1, done="target at 0.2 m"))
    assert (t.state, t.reason, t.done_by, t.ended_at) == (SUCCEEDED, "target at 0.2 m", BY_BRAIN, 1.1)
    assert not t.active
    assert advance(t, TickFacts(0.2, 1.2, done="again")) is t


def test_embodiment_success_is_labelled_as_such() -> None:
    t = advance(Task("a", "lift"), TickFacts(0.0, 1.0, success="cube lifted 4 cm"))
    assert t.state == SUCCEEDED and t.done_by == BY_EMBODIMENT
    assert t.reason == "embodiment success check: cube lifted 4 cm"


def test_time_limit_fails_on_the_loop_clock_and_a_clock_set_back_adds_nothing() -> None:
    t = Task("a", "go", time_limit_s=1.0)
    t = advance(t, TickFacts(5.0, 0.0))
    t = advance(t, TickFacts(5.6, 0.0))
    t = advance(t, TickFacts(0.0, 0.0))     # a new episode: sim time back to 0
    assert t.state == RUNNING and abs(t.elapsed_s - 0.6) < 1e-9
    t = advance(t, TickFacts(0.3, 0.0))
    assert t.state == RUNNING
    t = advance(t, TickFacts(0.4, 7.0))
    assert (t.state, t.reason, t.done_by, t.ended_at) == (FAILED, TIME_LIMIT, BY_TIME_LIMIT, 7.0)


def test_no_time_limit_runs_on() -> None:
    t = advance(Task("a", "go"), TickFacts(0.0, 0.0))
    assert advance(t, TickFacts(1e6, 0.0)).state == RUNNING


def test_a_new_instruction_supersedes_the_current_task() -> None:
    changes: list[Task] = []
    book = TaskBook(history=3, on_change=lambda b, t: changes.append(t))
    book.start("a", "go left", 0.0, 1.0)
    book.tick("a", TickFacts(0.0, 1.5))
    book.start("b", "go right", 0.0, 2.0)
    a, b = book.get("a"), book.current
    assert a is not None and b is not None
    assert (a.state, a.reason, a.ended_at) == (CANCELLED, "superseded by b", 2.0)
    assert (b.id, b.state) == ("b", ACCEPTED)
    assert [(t.id, t.state) for t in changes] == [("a", ACCEPTED), ("a", RUNNING), ("a", CANCELLED), ("b", ACCEPTED)]
    assert [t.id for t in book.recent()] == ["b", "a"]


def test_a_tick_on_an_old_instruction_changes_nothing() -> None:
    book = TaskBook()
    book.start("a", "go", 0.0, 0.0)
    book.start("b", "go", 0.0, 0.0)
    assert book.tick("a", TickFacts(0.0, 0.0, done="yes")) is None
    cur = book.current
    assert cur is not None and cur.id == "b" and cur.state == ACCEPTED


def test_tick_returns_the_task_that_ended() -> None:
    book = TaskBook()
    book.start("a", "go", 0.0, 0.0)
    assert book.tick("a", TickFacts(0.0, 0.0)) is None
    ended = book.tick("a", TickFacts(0.1, 0.0, done="arrived"))
    assert ended is not None and ended.state == SUCCEEDED
    assert book.tick("a", TickFacts(0.2, 0.0)) is None


def test_cancel_ends_only_an_active_task() -> None:
    book = TaskBook()
    assert book.cancel("stopped", 0.0) is None
    book.start("a", "go", 0.0, 0.0)
    t = book.cancel("stopped", 3.0)
    assert t is not None and (t.state, t.reason) == (CANCELLED, "stopped")
    assert book.cancel("stopped", 4.0) is None


def test_history_is_bounded_newest_first() -> None:
    book = TaskBook(history=2)
    for name in "abc":
        book.start(name, "go", 0.0, 0.0)
    assert [t.id for t in book.recent()] == ["c", "b"]
    assert book.get("a") is None


def test_restore_interrupts_the_task_that_was_running() -> None:
    book = TaskBook()
    running = advance(Task("a", "go", accepted_at=1.0), TickFacts(0.0, 2.0))
    done = Task("z", "old", state=SUCCEEDED)
    lost = book.restore([done, running], 9.0)
    assert lost is not None and (lost.id, lost.state, lost.done_by, lost.ended_at) == ("a", INTERRUPTED, BY_RESTART, 9.0)
    assert [(t.id, t.state) for t in book.recent()] == [("a", INTERRUPTED), ("z", SUCCEEDED)]
    assert TaskBook().restore([done], 9.0) is None


def test_state_file_round_trip_and_bad_files(tmp_path) -> None:
    path = tmp_path / "sub" / "tasks.json"
    store = TaskStore(path)
    assert store.load() == []
    t = advance(Task("a", "go", time_limit_s=5.0), TickFacts(1.0, 2.0, "brain", (1.0, 2.0), progress="p"))
    store.save([Task("z", "old", state=FAILED, reason=TIME_LIMIT), t])
    assert store.load() == [Task("z", "old", state=FAILED, reason=TIME_LIMIT), t]
    path.write_text("{not json")
    assert store.load() == []
    path.write_text(json.dumps({"version": 1, "tasks": [{"id": "a", "state": "exploded"}]}))
    assert store.load() == []


def test_brain_task_signal_is_optional_and_never_fatal() -> None:
    assert task_signal({"action": {}}) == (None, "")
    assert task_signal({"done": {"reason": "target reached"}, "progress": "servo"}) == ("target reached", "servo")
    assert task_signal({"done": {}}) == ("done", "")
    assert task_signal({"done": True, "progress": 3}) == (None, "")   # not the typed object: not done
    assert task_signal({"done": {"reason": "x" * 5000}})[0] == "x" * 200
    assert task_signal([1]) == (None, "")
