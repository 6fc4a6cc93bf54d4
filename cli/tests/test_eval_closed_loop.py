"""`cerebra eval` on the real sim, brain and cerebellum processes (small episode counts)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

# Figures that measure wall-clock time or scheduling, not the closed loop itself.
WALL_KEYS = {"wall_s", "brain_latency_ms_p50", "brain_latency_ms_p95", "status_ticks_missed"}


def _eval(*args: str, tmp: Path, name: str) -> tuple[dict, dict, str]:
    out_json, plot = tmp / f"{name}.json", tmp / f"{name}.png"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.main", "eval", *args, "--json", str(out_json),
                           "--plot", str(plot)], capture_output=True, text=True, timeout=400, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    last = proc.stdout.strip().splitlines()[-1]
    assert plot.stat().st_size > 10_000  # a real PNG with panels
    return json.loads(last), json.loads(out_json.read_text()), proc.stdout + proc.stderr


@pytest.mark.slow
def test_rule_brain_reaches_the_target_and_runs_are_deterministic(tmp_path: Path) -> None:
    args = ("--backend", "rule", "--scenario", "stage1", "--episodes", "2", "--seed", "0")
    first, rows, text = _eval(*args, tmp=tmp_path, name="a")
    assert "seed" in text and "success" in text and "eval [" in text  # table + progress bar
    assert first["episodes"] == 2 and first["success_rate"] == 1.0 and first["collisions"] == 0
    assert 0.7 <= first["spl"] <= 1.0 and first["mean_time_to_goal_s"] > 0
    assert first["decision_share"].get("brain", 0) > 0.5 and first["brain_latency_ms_p50"] > 0
    assert first["brain_hz"] == 2.0 and first["clock"] == "lockstep"
    for ep in rows["episodes"]:
        assert ep["outcome"] == "success" and ep["final_distance_m"] <= 0.55 and len(ep["trajectory"]) > 5
        assert ep["shortest_path_m"] <= ep["path_length_m"]
    second, rows2, _ = _eval(*args, tmp=tmp_path, name="b")
    strip = lambda d: {k: v for k, v in d.items() if k not in WALL_KEYS}  # noqa: E731
    assert strip(first) == strip(second)
    for a, b in zip(rows["episodes"], rows2["episodes"], strict=True):
        assert a["trajectory"] == b["trajectory"] and a["time_to_goal_s"] == b["time_to_goal_s"]


@pytest.mark.slow
def test_no_brain_runs_on_fallback_only_without_collisions(tmp_path: Path) -> None:
    summary, rows, _ = _eval("--backend", "none", "--scenario", "stage2", "--episodes", "1", "--seed", "1",
                             "--time-limit", "20", tmp=tmp_path, name="none")
    assert summary["episodes"] == 1 and summary["collisions"] == 0 and summary["time_limit_s"] == 20
    assert summary["sim_s"] == pytest.approx(20.0, abs=0.11)
    assert "brain" not in summary["decision_share"] and summary["decision_share"].get("fallback", 0) > 0.3
    assert summary["brain_calls"] == 0 and summary["brain_latency_ms_p50"] is None
    assert rows["episodes"][0]["path_length_m"] > 0.5  # the fallback drives forward


def test_eval_against_a_running_stack(tmp_path: Path) -> None:
    from cerebra.cli.evalstacks import start_stack

    stack = start_stack("rule", realtime=False, brain_hz=2.0, env={})
    try:
        spec = f"sim={stack.sim_addr},cerebellum={stack.cerebellum_addr},brain={stack.brain_url}"
        summary, rows, _ = _eval("--stack", spec, "--scenario", "stage1", "--episodes", "1", "--seed", "5",
                                 "--quiet", tmp=tmp_path, name="stack")
    finally:
        stack.stop()
    assert summary["clock"] == "external" and summary["brain_hz"] is None
    assert summary["episodes"] == 1 and rows["episodes"][0]["seed"] == 5
    assert summary["success_rate"] == 1.0 and summary["collisions"] == 0


def test_bad_stack_spec_is_refused() -> None:
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.main", "eval", "--stack", "sim=1.2.3.4:1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "--stack wants" in proc.stderr


def test_a_cerebellum_killed_mid_run_ends_the_eval_with_a_clear_error() -> None:
    import signal

    import grpc

    from cerebra.cli.evalstacks import start_stack
    from cerebra.common.polling import wait_until
    from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

    stack = start_stack("rule", realtime=False, brain_hz=2.0, env={})
    try:
        spec = f"sim={stack.sim_addr},cerebellum={stack.cerebellum_addr}"
        proc = subprocess.Popen([sys.executable, "-m", "cerebra.cli.main", "eval", "--stack", spec, "--scenario",
                                 "stage1", "--episodes", "3", "--quiet"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env={**os.environ, "MUJOCO_GL": "egl"})
        try:
            with grpc.insecure_channel(stack.cerebellum_addr) as ch:
                stub = cerebellum_pb2_grpc.CerebellumStub(ch)
                wait_until(lambda: stub.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=5).sim_time > 1.0,
                           timeout_s=240, what="the eval to drive the robot")
            assert stack.group is not None
            cb = stack.group["cerebellum"].proc
            assert cb is not None
            os.kill(cb.pid, signal.SIGKILL)
            _, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        stack.stop()
    assert proc.returncode == 1, err[-3000:]
    assert "cerebra eval: error:" in err and stack.cerebellum_addr in err and "Traceback" not in err, err[-3000:]
