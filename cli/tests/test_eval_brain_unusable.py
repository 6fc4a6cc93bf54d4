"""`cerebra eval` with a brain that can never serve stops within seconds with the brain's own reason (exit 1,
no traceback) instead of waiting 300 s; `--brain-may-fail` runs anyway and counts the failures."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from cerebra.cli.procs import BrainReadiness, BrainUnusableError
from cerebra.common.net import free_port


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_readiness_fails_fast_on_an_upstream_error_and_after_a_grace_when_unreachable():
    clock = Clock()
    r = BrainReadiness("http://unused/health", grace_s=10.0, clock=clock)
    with pytest.raises(BrainUnusableError, match="CLOUD_API_KEY"):
        r.judge({"ready": False, "upstream_error": "cloud: the upstream refuses our credentials; check CLOUD_API_KEY"})
    assert r.judge({"ready": False, "upstream_up": False, "upstream": "http://x/v1"}) is False
    clock.t = 9.0
    assert r.judge({"ready": False, "upstream_up": False}) is False
    assert r.judge({"ready": False, "upstream_up": True}) is False      # back: the grace starts over
    clock.t = 12.0
    assert r.judge({"ready": False, "upstream_up": False}) is False
    clock.t = 22.5
    with pytest.raises(BrainUnusableError, match="unreachable"):
        r.judge({"ready": False, "upstream_up": False, "upstream": "http://x/v1"})


def test_eval_with_an_unreachable_cloud_upstream_stops_within_seconds_naming_it(tmp_path):
    dead = f"http://127.0.0.1:{free_port()}/v1"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.main", "eval", "--backend", "cloud", "--scenario", "stage1",
                           "--episodes", "1", "--quiet", "--env", f"CLOUD_BASE_URL={dead}", "--env", "CLOUD_MODEL=m"],
                          capture_output=True, text=True, timeout=200, cwd=tmp_path,
                          env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    took = time.monotonic() - t0
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "unreachable" in proc.stderr and dead in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    print(f"eval gave up after {took:.1f} s")
    assert took < 120   # not the 300 s readiness wait (the sim and brain start first)
