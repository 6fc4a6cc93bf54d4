"""`cerebra record --source stack`: record what a running stack (lockstep sim, rule brain, cerebellum) does."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cerebra.cli.procs import ProcessGroup, ServiceProcess, console_script, free_port, grpc_ok, http_ok

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stack():
    sim_port, cb_port, brain_port = free_port(), free_port(), free_port()
    sim_addr, cb_addr, brain_url = f"127.0.0.1:{sim_port}", f"127.0.0.1:{cb_port}", f"http://127.0.0.1:{brain_port}"
    with ProcessGroup() as group:
        group.add(ServiceProcess("sim", [console_script("cerebra-sim"), "--host", "127.0.0.1", "--grpc-port",
                                         str(sim_port), "--metrics-port", str(free_port()), "--clock", "lockstep"],
                                 env={"MUJOCO_GL": "egl"}, ready=lambda: grpc_ok(sim_addr)), wait_s=180)
        group.add(ServiceProcess("brain", [console_script("cerebra-brain"), "--host", "127.0.0.1", "--port",
                                           str(brain_port)], env={"VLA_BACKEND": "rule"},
                                 ready=lambda: http_ok(f"{brain_url}/health")), wait_s=180)
        group.add(ServiceProcess("cerebellum", [console_script("cerebra-cerebellum"), "--host", "127.0.0.1",
                                                "--grpc-port", str(cb_port), "--metrics-port", str(free_port()),
                                                "--sim-addr", sim_addr, "--brain-url", brain_url, "--brain-hz", "2",
                                                "--lockstep"],
                                 ready=lambda: grpc_ok(cb_addr)), wait_s=120)
        yield sim_addr, cb_addr


def test_record_stack_pairs_observations_with_the_cerebellums_twists(stack: tuple[str, str], tmp_path: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    sim_addr, cb_addr = stack
    out = tmp_path / "stack"
    proc = subprocess.run(
        [sys.executable, "-m", "cerebra.cli.main", "record", "--no-progress", "--source", "stack", "--sim-addr",
         sim_addr, "--cerebellum-addr", cb_addr, "--scenario", "stage1", "--episodes", "1", "--seed", "0",
         "--max-attempts", "4", "--image-size", "64x48", "--out", str(out)],
        capture_output=True, text=True, timeout=400, env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and summary["source"] == "stack"
    ds = LeRobotDataset("cerebra/stage1_stack", root=out, video_backend="pyav")
    assert ds.meta.total_episodes == 1 and ds.fps == 10
    actions = np.asarray(ds.hf_dataset["action"], dtype=np.float64)
    states = np.asarray(ds.hf_dataset["observation.state"], dtype=np.float64)
    assert len(actions) > 10
    assert np.abs(actions[:, 0]).max() <= 0.26 + 1e-6 and np.abs(actions[:, 1]).max() <= 1.82 + 1e-6
    assert np.abs(actions).sum() > 0, "the stack drove the robot"
    # the twist recorded with frame k is the one the robot then executed: odometry at k+1 follows it
    aligned = np.abs(states[1:, :2] - actions[:-1]).mean()
    shifted = np.abs(states[:, :2] - actions).mean()
    assert aligned < 0.02 and aligned < shifted, (aligned, shifted)
    assert "white" in ds[0]["task"]


def test_a_cerebellum_killed_mid_episode_fails_the_recording_loudly(tmp_path: Path) -> None:
    """A dropped cerebellum stream is an error at once (exit 1, clear message), not a 600 s wait
    that then files the seed as rejected."""
    import signal

    import grpc

    from cerebra.cli.procs import brain_process, cerebellum_process, sim_process
    from cerebra.common.polling import wait_until
    from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

    with ProcessGroup() as group:
        sim, sim_addr, _ = sim_process(clock="lockstep")
        group.add(sim, wait_s=180)
        brain, brain_url = brain_process("rule")
        group.add(brain, wait_s=180)
        cb, cb_addr, _ = cerebellum_process(sim_addr=sim_addr, brain_url=brain_url, brain_hz=2.0, lockstep=True)
        group.add(cb, wait_s=120)
        out = tmp_path / "killed"
        rec = subprocess.Popen(
            [sys.executable, "-m", "cerebra.cli.main", "record", "--no-progress", "--source", "stack", "--sim-addr",
             sim_addr, "--cerebellum-addr", cb_addr, "--scenario", "stage1", "--episodes", "1", "--seed", "0",
             "--image-size", "32x24", "--out", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "MUJOCO_GL": "egl"})
        try:
            with grpc.insecure_channel(cb_addr) as ch:
                stub = cerebellum_pb2_grpc.CerebellumStub(ch)

                def driving() -> bool:
                    st = stub.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=5)
                    return bool(st.instruction) and st.sim_time > 1.0

                wait_until(driving, timeout_s=240, what="the recording to drive the robot")
            assert cb.proc is not None
            os.kill(cb.proc.pid, signal.SIGKILL)
            _, err = rec.communicate(timeout=120)  # the old recorder waited out --episode-timeout-s (600 s)
        finally:
            if rec.poll() is None:
                rec.kill()
                rec.wait()
    assert rec.returncode == 1, err[-3000:]
    assert "cerebellum status stream lost" in err and cb_addr in err and "Traceback" not in err, err[-3000:]
    side = json.loads((out / "cerebra_record.json").read_text())
    assert side["rejected"] == {} and side["kept"] == {}


def test_record_stack_with_expert_labels_records_what_the_expert_would_have_done(
        stack: tuple[str, str], tmp_path: Path) -> None:
    """DAgger relabelling: the rule brain drives, each frame's action is the expert's command for
    that state. On seed 3 the target starts out of view: the rule brain searches on the spot at
    0.6 rad/s, and every label of those frames asks for more, toward the expert's 1.2 rad/s."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    sim_addr, cb_addr = stack
    out = tmp_path / "dagger"
    proc = subprocess.run(
        [sys.executable, "-m", "cerebra.cli.main", "record", "--no-progress", "--source", "stack", "--label", "expert",
         "--search-first", "--sim-addr", sim_addr, "--cerebellum-addr", cb_addr, "--scenario", "stage1",
         "--episodes", "1", "--seed", "3", "--image-size", "64x48", "--out", str(out)],
        capture_output=True, text=True, timeout=400, env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    sidecar = json.loads((out / "cerebra_record.json").read_text())
    assert sidecar["label"] == "expert" and sidecar["outcomes"] == {"3": "success"}
    ds = LeRobotDataset("cerebra/stage1_stack", root=out, video_backend="pyav")
    actions = np.asarray(ds.hf_dataset["action"], dtype=np.float64)
    states = np.asarray(ds.hf_dataset["observation.state"], dtype=np.float64)
    # each label is one ramp step from the velocity measured in that frame (the expert's limits)
    assert np.all(np.abs(actions[:, 0] - states[:, 0]) <= 0.05 + 0.02)
    assert np.all(np.abs(actions[:, 1] - states[:, 1]) <= 0.2 + 0.05)
    search = slice(3, 20)  # the brain turns at its search rate; the target is not in view yet
    assert np.all(np.abs(states[search, 1] - 0.6) < 0.05), "the rule brain's search turn"
    assert np.all(actions[search, 0] == 0.0), "the expert searches on the spot"
    assert np.all(actions[search, 1] > states[search, 1] + 0.15), "labels ask for the expert's faster turn"
