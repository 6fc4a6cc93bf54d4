"""A LaserScan whose geometry is not finite and consistent, or that is over the ray limit, means stop,
counted as its own intervention (`bad_scan`); nothing of it reaches the obstacle checks."""

from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np
import pytest
from prometheus_client import generate_latest

from cerebra.cerebellum.actions import Cmd
from cerebra.cerebellum.control import INTERVENTIONS, Controller, Source, TickInput
from cerebra.cerebellum.metrics import Metrics
from cerebra.cerebellum.scan import digest_scan, lidar_reading, scan_from_proto
from cerebra.cerebellum.settings import CerebellumSettings
from cerebra.common.scan import MAX_SCAN_RAYS, scan_geometry_fault
from cerebra.v1 import sim_pb2

INC = math.radians(1.0)
NEAR = np.full(360, 0.25)   # every ray inside the hard-avoid distance


def cfg(**kw: Any) -> CerebellumSettings:
    return CerebellumSettings.model_validate(kw)


def decide(scan, brain: Cmd | None = None):
    return Controller(cfg()).step(TickInput(0.0, True, scan, 0.0, 0.0, brain))


@pytest.mark.parametrize("geometry", [
    dict(angle_increment=math.nan), dict(angle_increment=math.inf), dict(angle_min=math.nan),
    dict(angle_increment=0.0), dict(angle_increment=-INC), dict(angle_increment=math.radians(5)),
    dict(range_min=5.0), dict(range_min=math.nan), dict(range_max=math.nan), dict(range_max=math.inf),
    dict(range_min=-0.1), dict(range_max=0.0),
], ids=lambda g: ",".join(f"{k}={v:.3g}" for k, v in g.items()))
def test_a_scan_with_broken_geometry_stops_on_fallback_and_on_a_brain_action(geometry):
    """Today a NaN increment or range_min > range_max reads as "no front reading": fallback drives forward."""
    g = dict(angle_min=0.0, angle_increment=INC, range_min=0.12, range_max=3.5) | geometry
    scan = digest_scan(NEAR, g["angle_min"], g["angle_increment"], g["range_min"], g["range_max"], 0.0)
    assert scan.fault
    for brain in (None, Cmd(0.2, 0.0)):
        d = decide(scan, brain)
        assert (d.cmd, d.source, d.reason, d.intervention) == (Cmd(0, 0), Source.STOP, "bad_scan", "bad_scan")
    assert lidar_reading(scan, 0.4).front_m is None
    summary = scan.summary(0.4, 0.0)
    assert summary["ok"] is False and summary["reason"] == scan.fault
    json.dumps(summary, allow_nan=False)   # the brain's context stays valid JSON
    json.dumps(scan.full(), allow_nan=False)


def test_the_contract_scan_is_driven_on_and_keeps_its_hard_avoid():
    good = digest_scan(NEAR, 0.0, INC, 0.12, 3.5, 0.0)
    assert not good.fault
    d = decide(good)   # boxed in at 0.25 m: no forward motion, and not for a scan fault
    assert d.cmd.lin == 0.0 and d.intervention in ("hard_avoid", "blocked")
    far = decide(digest_scan(np.full(360, 3.0), 0.0, INC, 0.12, 3.5, 0.0))
    assert far.source is Source.FALLBACK and far.cmd.lin > 0


def test_a_scan_over_the_ray_limit_is_refused_before_it_is_digested():
    big = sim_pb2.LaserScan(angle_min=0.0, angle_increment=2 * math.pi / 100_000, range_min=0.12,
                            range_max=3.5, ranges=[0.25] * 100_000)
    t0 = time.perf_counter()
    scan = scan_from_proto(big)
    assert f"more than {MAX_SCAN_RAYS}" in scan.fault and scan.points.shape == (0, 2)
    assert time.perf_counter() - t0 < 0.05   # not copied into numpy, not put through the sectors
    assert decide(scan).intervention == "bad_scan"
    limit = sim_pb2.LaserScan(angle_min=0.0, angle_increment=2 * math.pi / MAX_SCAN_RAYS, range_min=0.12,
                              range_max=3.5, ranges=[0.25] * MAX_SCAN_RAYS)
    assert not scan_from_proto(limit).fault


def test_geometry_rule_accepts_an_empty_scan_and_a_partial_fan():
    assert scan_geometry_fault(0, math.nan, math.nan, math.nan, math.nan) == ""   # empty: its own stop
    assert scan_geometry_fault(181, -math.pi / 2, INC, 0.0, 10.0) == ""


def test_bad_scan_is_its_own_intervention_kind_exported_at_zero():
    assert "bad_scan" in INTERVENTIONS
    text = generate_latest(Metrics().registry).decode()
    assert 'cerebra_cerebellum_safety_interventions_total{kind="bad_scan"} 0.0' in text


# ---- a loop starved of CPU slows the robot (issue 22 item 4) -------------------------------------------

def test_a_late_tick_slows_the_command_in_proportion_to_its_lateness():
    far = digest_scan(np.full(360, 3.0), 0.0, INC, 0.12, 3.5, 0.0)
    ctl = Controller(cfg(accel_lin=0, accel_ang=0))
    on_time = [ctl.step(TickInput(i * 0.1, True, far, 0.0, 0.0, Cmd(0.2, 0.1))) for i in range(3)]
    assert all(d.source is Source.BRAIN and d.cmd == Cmd(0.2, 0.1) for d in on_time)
    late = ctl.step(TickInput(0.2 + 0.5, True, far, 0.0, 0.0, Cmd(0.2, 0.1)))   # 5 periods after the last
    assert (late.source, late.reason, late.intervention) == (Source.SAFETY_SLOWDOWN, "late_tick", "late_tick")
    assert late.cmd.lin == pytest.approx(0.2 * 0.2 / 0.5) and late.cmd.ang == pytest.approx(0.1 * 0.2 / 0.5)
    back = ctl.step(TickInput(0.8, True, far, 0.0, 0.0, Cmd(0.2, 0.1)))        # on time again
    assert back.source is Source.BRAIN and back.cmd == Cmd(0.2, 0.1)
