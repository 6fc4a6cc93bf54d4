"""`cerebra bench e2e`: the last stdout line is one JSON object of named figures (short windows)."""

from __future__ import annotations

import json
import subprocess
import sys


def test_bench_e2e_bandwidth_and_lockstep_latency() -> None:
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.bench_e2e", "--skip", "latency,robots",
                           "--bandwidth-s", "1.5", "--lockstep-steps", "30"],
                          capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    # A 320x240 JPEG plus a 360-ray scan: kilobytes per observation, far less without the image.
    assert 2000 < out["obs_stream_bytes_per_obs"] < 60000
    assert 1000 < out["obs_stream_no_image_bytes_per_obs"] < out["obs_stream_bytes_per_obs"]
    # The stream really flowed at about its 10 Hz (loose: a loaded machine publishes less often).
    assert out["obs_stream_measured_hz"] > 5 and out["obs_stream_no_image_measured_hz"] > 5
    assert out["e2e_lockstep_twists"] >= 30
    assert 0 < out["e2e_lockstep_obs_to_twist_ms_p50"] <= out["e2e_lockstep_obs_to_twist_ms_p95"]
    assert "e2e_realtime_obs_to_twist_ms_p50" not in out and "e2e_robots_at_10hz" not in out
