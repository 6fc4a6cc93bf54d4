"""The rule servo on real sim frames (tests/data). Closed loop with the real stack:
tests/integration/test_integration_rule_brain_closed_loop.py."""

from __future__ import annotations

import cv2
import pytest
from brain_testutil import sim_frame

from cerebra.brain import vision
from cerebra.brain.backends.rule import estimate


def action(resp) -> tuple[float, float]:
    assert resp.status_code == 200, resp.text
    a = resp.json()["action"]
    return a["linear_x"], a["angular_z"]


def reduced(name: str):
    ok, buf = cv2.imencode(".jpg", sim_frame(name))
    return cv2.imdecode(buf, cv2.IMREAD_REDUCED_COLOR_2)


@pytest.mark.parametrize(("name", "true_m"), [("sim_stage1_centre_0.47m.jpg", 0.47), ("sim_stage1_centre_0.6m.jpg", 0.6),
                                              ("sim_stage2_centre_0.8m.jpg", 0.8), ("sim_stage2_centre_0.43m.jpg", 0.43)])
def test_distance_from_apparent_width(name, true_m):
    target = vision.find_cylinder(reduced(name))
    assert target is not None
    bearing, dist = estimate(target)
    assert abs(bearing) < 0.05
    assert dist == pytest.approx(true_m, abs=0.05)


@pytest.mark.parametrize("name", ["sim_stage1_walls_only.jpg", "sim_stage2_obstacles_only.jpg"])
def test_walls_floor_sky_and_obstacles_are_not_the_target(name):
    assert vision.find_cylinder(reduced(name)) is None


def test_sim_target_right_turns_right(rule_brain):
    _, ang = action(rule_brain.act(image=sim_frame("sim_stage1_target_right.jpg")))
    assert ang < -0.2


def test_sim_target_left_turns_left(rule_brain):
    _, ang = action(rule_brain.act(image=cv2.flip(sim_frame("sim_stage1_target_right.jpg"), 1)))
    assert ang > 0.2


def test_sim_far_target_ahead_drives_and_near_one_slower(rule_brain):
    far, ang = action(rule_brain.act(image=sim_frame("sim_stage1_centre_1.9m.jpg")))
    assert far > 0.15 and abs(ang) < 0.1
    near, _ = action(rule_brain.act(image=sim_frame("sim_stage1_centre_0.6m.jpg")))
    assert 0 < near < far


@pytest.mark.parametrize("name", ["sim_stage1_centre_0.47m.jpg", "sim_stage2_centre_0.43m.jpg"])
def test_sim_target_in_reach_stops(rule_brain, name):
    assert action(rule_brain.act(image=sim_frame(name))) == (0.0, 0.0)


@pytest.mark.parametrize("name", ["sim_stage1_walls_only.jpg", "sim_stage2_obstacles_only.jpg"])
def test_sim_no_target_searches(rule_brain, name):
    lin, ang = action(rule_brain.act(image=sim_frame(name)))
    assert lin == 0 and ang != 0
