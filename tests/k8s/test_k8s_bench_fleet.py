"""`cerebra bench fleet` measures real robots: one short run end to end, plus its arithmetic."""

from __future__ import annotations

import json
import math
import subprocess
import sys

from cerebra.cli import bench_fleet, promtext


def test_k8s_bench_fleet_steps_double_up_to_the_robot_count():
    assert bench_fleet.parse_steps("", 1) == [1]
    assert bench_fleet.parse_steps("", 6) == [1, 2, 4, 6]
    assert bench_fleet.parse_steps("", 8) == [1, 2, 4, 8]
    assert bench_fleet.parse_steps("3,1,3", 4) == [1, 3]


def test_k8s_bench_fleet_quantile_reads_a_cumulative_histogram():
    cum = {0.09: 0.0, 0.1: 50.0, 0.11: 99.0, 0.15: 100.0, math.inf: 100.0}
    assert 0.09 < promtext.quantile(cum, 0.5) <= 0.1
    assert 0.11 < promtext.quantile(cum, 0.995) <= 0.15
    assert promtext.quantile({0.1: 0.0, math.inf: 0.0}, 0.5) is None
    a, b = {0.1: 5.0, math.inf: 6.0}, {0.1: 15.0, math.inf: 20.0}
    assert promtext.diff_buckets(a, b) == {0.1: 10.0, math.inf: 14.0}


def test_k8s_bench_fleet_runs_a_robot_and_reports_its_cost():
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.bench_fleet", "--robots", "1", "--window-s", "3",
                           "--warmup-s", "1"], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    (step,) = result["fleet_steps"]
    # loose bounds (shared, loaded CI machines): the cerebellum ticked and the sim ran on the wall clock
    assert step["robots"] == 1 and step["tick_hz"] > 2, step
    assert step["obs_hz"] > 2 and step["sim_rtf_min"] > 0.2, step
    assert 0 < result["fleet_robot_cpu_cores"] < 2
    assert result["fleet_robot_rss_mb"] > 50  # two real Python processes
    assert result["fleet_projected_robots_per_core"] > 0
