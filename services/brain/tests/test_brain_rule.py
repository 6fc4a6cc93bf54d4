"""Rule brain over real HTTP: keywords and the visual servo toward the white cylinder."""

from __future__ import annotations

import numpy as np
import pytest
from brain_testutil import scene

from cerebra.brain import vision

SCAN_OPEN = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 3.0, "left_min_m": 2.0,
                                               "right_min_m": 2.0, "global_min_m": 1.5}}


def action(resp) -> tuple[float, float]:
    assert resp.status_code == 200, resp.text
    a = resp.json()["action"]
    return a["linear_x"], a["angular_z"]


def test_cylinder_left_turns_left(rule_brain):
    lin, ang = action(rule_brain.act(image=scene(cx=60)))
    assert ang > 0.2


def test_cylinder_right_turns_right(rule_brain):
    lin, ang = action(rule_brain.act(image=scene(cx=260)))
    assert ang < -0.2


def test_cylinder_centre_far_drives_straight(rule_brain):
    lin, ang = action(rule_brain.act(image=scene(cx=160, width=24, height=60, bottom=150)))
    assert lin >= 0.15 and abs(ang) < 0.1


def test_approach_slows_as_the_cylinder_grows(rule_brain):
    far, _ = action(rule_brain.act(image=scene(cx=160, width=24, height=60, bottom=150)))
    mid, _ = action(rule_brain.act(image=scene(cx=160, width=60, height=140, bottom=200)))
    assert far > mid > 0


def test_cylinder_filling_the_lower_centre_stops(rule_brain):
    resp = rule_brain.act(image=scene(cx=160, width=120, height=240, bottom=240))
    assert action(resp) == (0.0, 0.0)
    assert "stop" in resp.json()["raw"]


def test_no_cylinder_searches_by_turning(rule_brain):
    lin, ang = action(rule_brain.act(image=scene(width=0)))
    assert lin == 0 and ang != 0


def test_search_side_follows_the_instruction(rule_brain):
    _, ang = action(rule_brain.act("find the cylinder on your right", image=scene(width=0)))
    assert ang < 0


def test_dark_image_turns(rule_brain):
    lin, ang = action(rule_brain.act(image=np.full((240, 320, 3), 20, np.uint8)))
    assert lin == 0 and ang == pytest.approx(0.8)


@pytest.mark.parametrize("wall", [(235, 235, 235), (250, 250, 250)])
def test_white_wall_band_is_not_a_cylinder(rule_brain, wall):
    """A bright wall across the view is white but not cylinder-shaped: search, don't approach."""
    lin, ang = action(rule_brain.act(image=scene(width=0, wall=wall)))
    assert lin == 0 and ang != 0


def test_white_floor_is_not_a_cylinder():
    img = scene(width=0)
    img[150:] = 240
    assert vision.find_cylinder(img) is None


def test_white_wedge_is_not_a_cylinder():
    """A wall seen at an angle is a trapezoid/wedge: its width changes row by row."""
    img = scene(width=0)
    for row in range(60, 200):
        img[row, 20:20 + (row - 55)] = 245
    assert vision.find_cylinder(img) is None


def test_obstacle_in_front_of_a_far_target_steers_round(rule_brain):
    ctx = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 0.5, "left_min_m": 1.8, "right_min_m": 0.6}}
    lin, ang = action(rule_brain.act(image=scene(cx=160, width=24, height=60, bottom=150), sensor_context=ctx))
    assert lin == 0 and ang > 0


def test_lidar_range_refines_the_stop(rule_brain):
    """Target straight ahead, vision says ~0.6 m, the lidar says 0.46 m: it is time to stop."""
    img = scene(cx=160, width=90, height=200, bottom=240)
    ctx = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 0.46, "left_min_m": 2, "right_min_m": 2}}
    assert action(rule_brain.act(image=img, sensor_context=ctx)) == (0.0, 0.0)
    far_lin, _ = action(rule_brain.act(image=img, sensor_context=SCAN_OPEN))
    assert far_lin > 0


@pytest.mark.parametrize(("instruction", "expected"), [
    ("stop", (0.0, 0.0)),
    ("HALT now!", (0.0, 0.0)),
    ("turn left", (0.0, 0.8)),
    ("Right.", (0.0, -0.8)),
    ("go back", (-0.15, 0.0)),
    ("stop turning left", (0.0, 0.0)),
])
def test_keywords(rule_brain, instruction, expected):
    resp = rule_brain.act(instruction, image=scene(cx=60))
    assert action(resp) == pytest.approx(expected)
    assert resp.json()["raw"].startswith("keyword")


@pytest.mark.parametrize("instruction", ["drive toward the bright thing", "look at the background",
                                         "go to the white cylinder", "copyright leftover"])
def test_keywords_match_whole_words_only(rule_brain, instruction):
    """'bright' is not 'right', 'background' is not 'back': these go to the servo (cylinder on the left)."""
    resp = rule_brain.act(instruction, image=scene(cx=60))
    lin, ang = action(resp)
    assert not resp.json()["raw"].startswith("keyword")
    assert ang > 0.2


def test_response_is_a_short_plan(rule_brain):
    """By default the servo answers with a 1 s plan (10 x 0.1 s): the cerebellum asks again halfway."""
    body = rule_brain.act(image=scene()).json()
    assert set(body) == {"action", "actions", "action_dt_s", "model", "raw", "latency_ms"}
    assert len(body["actions"]) == 10 and body["action_dt_s"] == pytest.approx(0.1)
    assert body["actions"][0] == body["action"]
    assert body["model"].startswith("rule")
    assert body["latency_ms"] > 0


def test_single_action_mode(brain_factory):
    brain = brain_factory("--backend", "rule", "--rule-chunk", "1")
    body = brain.act(image=scene(cx=60)).json()
    assert set(body) == {"action", "model", "raw", "latency_ms"}
    assert body["action"]["angular_z"] > 0


def test_brain_range_clamp(brain_factory):
    brain = brain_factory("--backend", "rule", "--max-ang", "0.3")
    _, ang = action(brain.act("turn left", image=scene()))
    assert ang == pytest.approx(0.3)


def test_obstacle_seen_on_the_way_steers_for_a_gap_while_moving(rule_brain):
    """A blue obstacle between the robot and a far target: head for the free side, still moving forward."""
    img = scene(cx=160, width=24, height=60, bottom=150)
    img[140:160, 150:215] = (200, 60, 20)  # saturated blue block on the floor ~0.6 m ahead (BGR), a bit right
    resp = rule_brain.act(image=img, sensor_context=SCAN_OPEN)
    lin, ang = action(resp)
    assert "gap" in resp.json()["raw"]
    assert ang != 0 and lin > 0
    clear_lin, clear_ang = action(rule_brain.act(image=scene(cx=160, width=24, height=60, bottom=150),
                                                 sensor_context=SCAN_OPEN))
    assert clear_lin > lin and abs(clear_ang) < abs(ang)


def test_done_only_when_the_servo_arrives(rule_brain):
    """The task contract: `done` {reason} with the stop at the target, nothing while approaching or searching."""
    arrived = rule_brain.act(image=scene(cx=160, width=120, height=240, bottom=240)).json()
    assert arrived["done"]["reason"].startswith("target reached: ")
    for image in (scene(cx=160, width=24, height=60, bottom=150), scene(width=0), scene(cx=60)):
        assert "done" not in rule_brain.act(image=image).json()
    assert "done" not in rule_brain.act(instruction="stop", image=scene(width=0)).json()
