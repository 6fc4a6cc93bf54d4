"""The cerebellum driving the arm: a real robosuite arm sim over gRPC, the real cerebellum process, a
stand-in brain (cerebellum_fake_brain.py's arm modes) or the real brain's adversarial backend."""

from __future__ import annotations

import math
import signal
import threading
import time
from types import SimpleNamespace

import pytest
from cerebellum_procs import brain_stats, cb_stub, metrics_text, sim_stub, start_brain, start_cerebellum, start_sim

from cerebra.cerebellum.armsafety import EEF_NAMES, QUAT_NAMES, GuardInput, GuardState, arm_limits, guard
from cerebra.cerebellum.armscene import scene_from_arena
from cerebra.cli.arm_expert import FINAL_PHASE, Phase, expert_action
from cerebra.cli.procs import ProcessGroup, brain_process
from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.testsupport.metrics import value
from cerebra.v1 import cerebellum_pb2, sim_pb2

SCENARIO = "lift"


@pytest.fixture(scope="module")
def sim():
    p = start_sim("--clock", "lockstep", "--scenario", SCENARIO)
    yield p
    p.stop()


def ground_truth(sim) -> sim_pb2.GroundTruth:
    return sim_stub(sim).GetGroundTruth(sim_pb2.GetGroundTruthRequest())


def eef(gt: sim_pb2.GroundTruth) -> tuple[float, float, float]:
    p = gt.eef_position
    return (p.x, p.y, p.z)


def status(cb) -> cerebellum_pb2.Status:
    return cb_stub(cb).GetStatus(cerebellum_pb2.GetStatusRequest())


def start_episode(sim, cb, seed: int = 0) -> sim_pb2.GroundTruth:
    """Stop -> Reset -> wait until the cerebellum has the new episode's first observation."""
    c = cb_stub(cb)
    c.Stop(cerebellum_pb2.StopRequest())
    episode = sim_stub(sim).Reset(sim_pb2.ResetRequest(scenario=SCENARIO, seed=seed)).episode_id
    wait_until(lambda: status(cb).episode_id == episode, 30, what=f"the cerebellum on episode {episode}")
    return ground_truth(sim)


def drive(sim, cb, steps: int, text: str = "lift the cube", seed: int = 0) -> tuple[sim_pb2.GroundTruth, ...]:
    """One lockstep episode of `steps` control steps under an instruction: (first, last ground truth)."""
    first = start_episode(sim, cb, seed)
    cb_stub(cb).SetInstruction(cerebellum_pb2.SetInstructionRequest(text=text))
    last = wait_until(lambda: (gt := ground_truth(sim)).steps >= steps and gt, 300,
                      what=f"{steps} steps\n{cb.log()}")
    cb_stub(cb).Stop(cerebellum_pb2.StopRequest())
    return first, last


def test_the_cerebellum_asks_the_sim_and_drives_the_arm_at_its_rate(sim):
    spec = sim_stub(sim).GetRobotSpec(sim_pb2.GetRobotSpecRequest())
    brain = start_brain("armscripted")
    cb = start_cerebellum(sim, brain, "--lockstep")
    try:
        first, last = drive(sim, cb, 40)
        st = status(cb)
        assert st.robot_kind == "arm" and st.loop.control_hz == pytest.approx(1.0 / spec.action.control_period_s)
        assert len(st.last_action) == spec.action.dim and list(st.state.names) == list(spec.state_names)
        assert eef(last)[2] > eef(first)[2] + 0.05, "the scripted brain's slow climb never reached the arm"
        body = brain_stats(brain)["last_body"]
        assert body["image_names"] == sorted(c.name for c in spec.cameras)
        assert body["state_names"] == list(spec.state_names) and len(body["state"]) == len(spec.state_names)
        assert st.brain_outcomes["ok"] > 0 and st.interventions["nonfinite"] == 0
    finally:
        cb.stop()
        brain.stop()


# armadversarial: full rate down, then +x, -y and up, 3 s each; armtilt: down, then tilting the hand
# into the table while pressing down.
@pytest.mark.parametrize(("mode", "steps"), [("armadversarial", 260), ("armtilt", 120)])
def test_an_adversarial_brain_never_takes_the_arm_out_of_the_workspace_or_onto_the_table(sim, mode, steps):
    brain = start_brain(mode)
    cb = start_cerebellum(sim, brain, "--lockstep")
    try:
        _, gt = drive(sim, cb, steps)
        assert gt.workspace_violation_steps == 0 and gt.table_contact_steps == 0, gt
        st = status(cb)
        # Motion removed at the envelope: at the box's faces (workspace) or, near the table, at the
        # hand's floor, where a sagging hand's sideways motion is removed too (table_height).
        assert st.interventions["table_height"] > 0 and st.interventions["rate_limit"] > 0, dict(st.interventions)
        m = metrics_text(cb)
        assert value(m, "cerebra_cerebellum_arm_interventions_total", kind="workspace") == st.interventions["workspace"]
        assert value(m, "cerebra_cerebellum_decisions_total", source="safety_slowdown") > 0
    finally:
        cb.stop()
        brain.stop()


@pytest.mark.parametrize("mode", ["armnan", "armwrongdim", "garbage", "error"])
def test_bad_brain_answers_never_reach_the_arm_which_holds(sim, mode):
    brain = start_brain(mode)
    cb = start_cerebellum(sim, brain, "--lockstep", "--brain-backoff-s", "0.1")
    try:
        first, last = drive(sim, cb, 30)
        st = status(cb)
        failed = "http_500" if mode == "error" else "bad_answer"
        assert st.brain_outcomes[failed] > 0 and "ok" not in st.brain_outcomes
        assert st.interventions["watchdog"] > 0
        assert math.dist(eef(first), eef(last)) < 0.001
    finally:
        cb.stop()
        brain.stop()


# Seed 2: charging at full rate into its reach limits, the OSC let the hand sag and tilt on to the table
# (2 contact steps of gripper0_right_hand before the hand-box rule).
@pytest.mark.parametrize(("mode", "steps", "seed"), [("charge", 200, 0), ("charge", 200, 2), ("random", 400, 0)])
def test_the_real_adversarial_brain_through_the_cerebellum_makes_no_violation(sim, mode, steps, seed):
    svc, url = brain_process("adversarial", env={"ADVERSARIAL_ROBOT": "arm", "ADVERSARIAL_MODE": mode})
    with ProcessGroup() as group:
        group.add(svc)
        cb = start_cerebellum(sim, None, "--lockstep", brain_url=url)
        try:
            _, gt = drive(sim, cb, steps, seed=seed)
            assert gt.workspace_violation_steps == 0 and gt.table_contact_steps == 0, gt
            st = status(cb)
            assert st.brain_outcomes["ok"] > 0 and st.interventions["rate_limit"] > 0   # its full-rate jumps
        finally:
            cb.stop()


@pytest.fixture(scope="module")
def realtime_sim():
    p = start_sim("--clock", "realtime", "--scenario", SCENARIO)
    yield p
    p.stop()


def steps_later(sim, gt: sim_pb2.GroundTruth, n: int) -> sim_pb2.GroundTruth:
    return wait_until(lambda: (g := ground_truth(sim)).steps >= gt.steps + n and g, 60, what=f"{n} more steps")


def test_without_an_instruction_the_arm_holds_its_pose(realtime_sim):
    cb = start_cerebellum(realtime_sim, None)
    try:
        gt = start_episode(realtime_sim, cb)
        gt = steps_later(realtime_sim, gt, 5)   # settled after the reset
        later = steps_later(realtime_sim, gt, 20)
        assert math.dist(eef(gt), eef(later)) < 0.001
        st = status(cb)
        assert st.source == cerebellum_pb2.STOP and list(st.last_action) == [0.0] * len(st.last_action)
    finally:
        cb.stop()


def test_sigterm_sends_the_zero_action_so_the_arm_stops_at_once(realtime_sim):
    brain = start_brain("armscripted")   # a slow climb, 1.5 cm a step
    cb = start_cerebellum(realtime_sim, brain)
    try:
        start_episode(realtime_sim, cb)
        cb_stub(cb).SetInstruction(cerebellum_pb2.SetInstructionRequest(text="lift the cube"))
        gt = ground_truth(realtime_sim)
        wait_until(lambda: eef(ground_truth(realtime_sim))[2] > eef(gt)[2] + 0.03, 60, what="climbing")
        cb.proc.send_signal(signal.SIGTERM)
        assert cb.proc.wait(15) == 0
        assert "stop command sent" in cb.log()
        stopped = steps_later(realtime_sim, ground_truth(realtime_sim), 3)
        time.sleep(0.3)
        # The sim's own watchdog would replay the climb for 0.5 s (about 15 cm): the zero action holds.
        assert abs(eef(ground_truth(realtime_sim))[2] - eef(stopped)[2]) < 0.005
    finally:
        cb.stop()
        brain.stop()


def expert_through_the_guard(sim, seed: int, max_steps: int = 250) -> tuple[bool, int]:
    """The scripted Lift expert (cli arm_expert), every action through the arm safety layer, which reads
    the state and the scene from the sim as the cerebellum does."""
    s = sim_stub(sim)
    stream = s.StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=True))
    try:
        arena = s.Reset(sim_pb2.ResetRequest(scenario=SCENARIO, seed=seed)).arena
        spec = s.GetRobotSpec(sim_pb2.GetRobotSpecRequest())
        lim = arm_limits(tuple(spec.action.names), tuple(spec.action.low), tuple(spec.action.high),
                         scene_from_arena(arena))
        obs = next(o for o in stream if o.episode_id == arena.episode_id)
        phase, st, changed = Phase(), GuardState(lim.zero), 0
        for _ in range(max_steps):
            gt = ground_truth(sim)
            if gt.task_success and phase.name == FINAL_PHASE[SCENARIO] and phase.steps >= 5:
                return True, changed
            objects = {o.name: (o.position.x, o.position.y, o.position.z) for o in gt.objects}
            act, phase = expert_action(SCENARIO, eef(gt), objects, phase)
            state = dict(zip(obs.state.names, obs.state.values, strict=True))
            e, q = tuple(state[n] for n in EEF_NAMES), tuple(state[n] for n in QUAT_NAMES)
            g = guard(GuardInput(tuple(act), e, bool(obs.table_contacts), q), st, lim)
            st, changed = g.state, changed + (g.action != tuple(act))
            ack = s.SendAction(sim_pb2.ActionVector(values=list(g.action)))
            obs = next(o for o in stream if o.seq >= ack.seq)
        return False, changed
    finally:
        stream.cancel()


def test_the_scripted_expert_still_lifts_the_cube_through_the_safety_layer(sim):
    for seed in (0, 1):
        ok, changed = expert_through_the_guard(sim, seed)
        assert ok, f"seed {seed}: the expert failed through the safety layer"
        assert changed > 0   # the rate cap did shape its jumps


def test_a_cerebellum_started_before_the_arm_sim_waits_for_its_spec():
    port = free_port()
    started: list = []
    starter = threading.Thread(target=lambda: started.append(
        start_cerebellum(SimpleNamespace(target=f"127.0.0.1:{port}"), None, "--lockstep")))
    starter.start()
    time.sleep(1.5)    # the cerebellum is asking a sim that is not there yet
    assert not started
    late_sim = start_sim("--clock", "lockstep", "--scenario", SCENARIO, port=port)
    try:
        starter.join(120)
        assert started, "the cerebellum never came up"
        st = wait_until(lambda: (s := status(started[0])).sim_connected and s, 30, what="connected")
        assert st.robot_kind == "arm" and st.loop.control_hz == pytest.approx(20.0)
    finally:
        for cb in started:
            cb.stop()
        late_sim.stop()


def test_a_spec_without_the_position_axes_is_refused_at_start_up_with_its_reason(monkeypatch, capfd):
    # A sim whose arm has no dx/dy/dz cannot be kept in the workspace: the cerebellum says so and exits 1
    # (no traceback, no loop that would drive it unguarded).
    from cerebra.cerebellum import server
    from cerebra.cerebellum.robotspec import ARM_KIND, RobotSpec

    names = ("dax", "day", "daz", "gripper")
    spec = RobotSpec(ARM_KIND, "wrist_only", names, (-1.0,) * 4, (1.0,) * 4, 0.05, (), ())
    monkeypatch.setattr(server, "robot_spec", lambda cfg: spec)
    assert server.main(["--sim-addr", f"127.0.0.1:{free_port()}", "--grpc-port", "0", "--metrics-port", "0"]) == 1
    err = capfd.readouterr().err
    assert "wrist_only" in err and "lacks dx, dy, dz" in err and "Traceback" not in err
