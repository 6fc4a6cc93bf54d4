"""Tasks without processes: the lifecycle state machine, the task book, the state file and the brain's done."""

from __future__ import annotations

import json
import math

import grpc
import pytest
from cerebellum_procs import cb_stub, metrics_text, settled_status, start_brain, start_cerebellum, start_sim

from cerebra.cerebellum.brain import task_signal
from cerebra.cerebellum.successcheck import SuccessCheck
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
from cerebra.common.polling import wait_until
from cerebra.v1 import cerebellum_pb2, sim_pb2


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


# ---- the wiring: real sim, cerebellum processes, stand-in brain -----------------------------------------

@pytest.fixture(scope="module")
def sim():
    p = start_sim()
    yield p
    p.stop()


def _task(stub, ident: str) -> cerebellum_pb2.Task:
    return stub.GetTask(cerebellum_pb2.GetTaskRequest(id=ident))


def test_a_task_goes_from_accepted_to_succeeded_and_the_robot_stops(sim, tmp_path):
    brain = start_brain("done")
    cb = start_cerebellum(sim, brain, "--brain-hz", "5", "--task-state-file", str(tmp_path / "tasks.json"))
    try:
        stub = cb_stub(cb)
        ack = stub.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="wander", id="t1", time_limit_s=1.0))
        assert (ack.task.id, ack.task.state, ack.task.time_limit_s) == ("t1", cerebellum_pb2.TASK_ACCEPTED, 1.0)
        wait_until(lambda: _task(stub, "t1").state == cerebellum_pb2.TASK_FAILED, 20)
        t1 = _task(stub, "t1")
        assert (t1.reason, t1.done_by) == ("time limit", "time_limit") and t1.elapsed_s >= 1.0 - 1e-6
        assert t1.feedback.brain_progress == "fake: on my way" and t1.feedback.distance_m > 0.0
        stub.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="wander", id="t2"))
        stub.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="finish the job", id="t3"))
        t2 = _task(stub, "t2")
        assert (t2.state, t2.reason) == (cerebellum_pb2.TASK_CANCELLED, "superseded by t3")
        wait_until(lambda: _task(stub, "t3").state == cerebellum_pb2.TASK_SUCCEEDED, 20)
        t3 = _task(stub, "t3")
        assert (t3.reason, t3.done_by) == ("fake: finished", "brain") and t3.started_at >= t3.accepted_at > 0
        # done => stop: the instruction is cleared and the loop sends zero twists.
        st = settled_status(cb)
        assert st.instruction == "" and st.task.id == "t3" and st.task.state == cerebellum_pb2.TASK_SUCCEEDED
        assert (st.last_twist.linear_x, st.last_twist.angular_z) == (0.0, 0.0)
        assert [t.id for t in stub.ListTasks(cerebellum_pb2.ListTasksRequest()).tasks] == ["t3", "t2", "t1"]
        with pytest.raises(grpc.RpcError) as err:
            _task(stub, "nope")
        assert err.value.code() == grpc.StatusCode.NOT_FOUND
        text = metrics_text(cb)
        for outcome, n in (("succeeded", 1), ("failed", 1), ("cancelled", 1)):
            assert f'cerebra_cerebellum_tasks_total{{outcome="{outcome}"}} {n}.0' in text
    finally:
        cb.stop()
        brain.stop()


def test_a_cerebellum_killed_mid_task_reports_it_interrupted_after_the_restart(sim, tmp_path):
    brain = start_brain("done")
    state = str(tmp_path / "tasks.json")
    cb = start_cerebellum(sim, brain, "--brain-hz", "5", "--task-state-file", state)
    try:
        stub = cb_stub(cb)
        stub.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="wander", id="w1"))
        wait_until(lambda: _task(stub, "w1").state == cerebellum_pb2.TASK_RUNNING, 20)
        cb.stop(sig_kill=True)
        cb = start_cerebellum(sim, brain, "--brain-hz", "5", "--task-state-file", state)
        stub = cb_stub(cb)
        st = stub.GetStatus(cerebellum_pb2.GetStatusRequest())
        assert st.instruction == "" and st.task.id == "w1"
        assert (st.task.state, st.task.done_by) == (cerebellum_pb2.TASK_INTERRUPTED, "restart")
        assert "restarted" in st.task.reason
        assert 'cerebra_cerebellum_tasks_total{outcome="interrupted"} 1.0' in metrics_text(cb)
    finally:
        cb.stop()
        brain.stop()


# ---- the embodiment's success check (opt-in, for brains that never say done) ------------------------------

def test_success_check_reads_the_sims_verdict_for_its_episode_only() -> None:
    answers: list[object] = [
        sim_pb2.GroundTruth(episode_id="e1", scenario="lift", task_success=False),
        sim_pb2.GroundTruth(episode_id="e1", scenario="lift", task_success=True),
        sim_pb2.GroundTruth(episode_id="e2", scenario="stage1", reached=True, distance_to_target=0.41),
    ]

    def ground_truth() -> object:
        a = answers.pop(0)
        if isinstance(a, Exception):
            raise a
        return a

    check = SuccessCheck(ground_truth)
    assert check.success("e1") is None                      # nothing seen yet
    check.poll()
    assert check.success("e1") is None
    check.poll()
    assert check.success("e1") == "the sim's task_success (lift)" and check.success("e0") is None
    check.poll()
    assert check.success("e1") is None and check.success("e2") == "the sim's reached (0.41 m from the target, at rest)"
    answers.append(FakeRpcError())
    check.poll()                                             # a failed look keeps the last verdict
    assert check.success("e2") is not None and check.success("") is None


class FakeRpcError(grpc.RpcError):
    def code(self) -> grpc.StatusCode:
        return grpc.StatusCode.FAILED_PRECONDITION
