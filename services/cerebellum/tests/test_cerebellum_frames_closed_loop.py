"""Frames on demand in the closed loop (issue 26): real `cerebra-sim` (lockstep), a stand-in brain and
the real cerebellum process. The cerebellum asks the sim for a frame only when a brain request falls
due, so the sim renders a fraction of the steps; every request still carries its image, and the episode
comes out exactly as with every frame rendered."""

from __future__ import annotations

import threading
import urllib.request

import pytest
from cerebellum_procs import (
    brain_stats,
    cb_stub,
    run_episode,
    settled_status,
    sim_stub,
    start_brain,
    start_cerebellum,
    start_sim,
)

from cerebra.common.polling import wait_until
from cerebra.v1 import cerebellum_pb2, sim_pb2


def rendered(sim, camera: str) -> float:
    with urllib.request.urlopen(f"http://127.0.0.1:{sim.metrics_port}/metrics", timeout=5) as r:
        text = r.read().decode()
    series = f'cerebra_sim_frames_rendered_total{{camera="{camera}"}} '
    return float(next(line for line in text.splitlines() if line.startswith(series)).rsplit(" ", 1)[1])


class Track:
    """Every observation's odometry (mobile) or state (arm) by sim time, from an image-less stream."""

    def __init__(self, sim) -> None:
        self.call = sim_stub(sim).StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=True))
        self.by_time: dict[float, tuple[float, ...]] = {}
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        try:
            for o in self.call:
                self.by_time[round(o.sim_time, 6)] = (o.odom.x, o.odom.y, o.odom.yaw, *o.state.values)
        except Exception:
            pass

    def upto(self, t: float) -> list[tuple[float, tuple[float, ...]]]:
        self.call.cancel()
        return sorted((k, v) for k, v in self.by_time.items() if 0 < k <= t)


@pytest.fixture(scope="module")
def sim(shared_lockstep_sim):
    return shared_lockstep_sim   # the package's one lockstep sim (conftest)


def mobile_run(sim, *flags: str) -> tuple[list, int, float, dict]:
    """One 3 s episode at brain 2 Hz: (the path, brain requests, frames rendered, the brain's stats)."""
    brain = start_brain("random", seed=4)
    cb = start_cerebellum(sim, brain, "--lockstep", "--brain-hz", "2", *flags)
    try:
        track = Track(sim)
        before = rendered(sim, "front")
        run_episode(sim, cb, "stage2", 3, sim_seconds=3.0)
        st = settled_status(cb)
        return track.upto(3.0), st.brain_requests, rendered(sim, "front") - before, brain_stats(brain)
    finally:
        cb.stop()
        brain.stop()


def test_the_mobile_base_renders_only_for_brain_requests_and_drives_the_same(sim):
    path_all, _, frames_all, _ = mobile_run(sim, "--no-frames-on-demand")
    path, requests, frames, stats = mobile_run(sim)
    assert len(path) == 30 and path == path_all   # the same path, step by step
    assert frames_all >= 30                       # every step
    assert 6 <= frames <= requests + 1 < frames_all / 3   # the reset's, then one per request
    assert stats["bad_bodies"] == 0 and stats["last_body"]["image_len"] > 1000


@pytest.fixture(scope="module")
def arm_sim():
    p = start_sim("--clock", "lockstep", "--scenario", "lift", "--arm-camera-width", "64",
                  "--arm-camera-height", "64")
    yield p
    p.stop()


def arm_run(sim, *flags: str) -> tuple[list, int, float, dict]:
    """40+ steps of lift under chunked answers: (the state path, brain requests, frames rendered per step,
    the brain's stats)."""
    brain = start_brain("armscripted")
    cb = start_cerebellum(sim, brain, "--lockstep", "--brain-hz", "2", *flags)
    c, s = cb_stub(cb), sim_stub(sim)
    try:
        track = Track(sim)
        c.Stop(cerebellum_pb2.StopRequest())
        before = rendered(sim, "agentview")
        episode = s.Reset(sim_pb2.ResetRequest(scenario="lift", seed=1)).episode_id
        wait_until(lambda: c.GetStatus(cerebellum_pb2.GetStatusRequest()).episode_id == episode, 30,
                   what="the new episode")
        c.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="lift the cube"))
        wait_until(lambda: s.GetGroundTruth(sim_pb2.GetGroundTruthRequest()).steps >= 40, 300, what="40 steps")
        st = settled_status(cb)
        steps = s.GetGroundTruth(sim_pb2.GetGroundTruthRequest()).steps
        return track.upto(2.0), st.brain_requests, (rendered(sim, "agentview") - before) / steps, brain_stats(brain)
    finally:
        cb.stop()
        brain.stop()


def test_the_arm_renders_only_for_brain_requests_and_moves_the_same(arm_sim):
    path_all, _, frames_all, _ = arm_run(arm_sim, "--no-frames-on-demand")
    path, requests, frames, stats = arm_run(arm_sim)
    assert len(path) == 40 and path == path_all    # the same state, step by step
    assert requests >= 4
    assert frames_all >= 1.0 and frames < 0.5      # rendered per step: every step, then about one in three
    assert stats["bad_bodies"] == 0 and sorted(stats["last_body"]["image_names"]) == \
        ["agentview", "robot0_eye_in_hand"]
