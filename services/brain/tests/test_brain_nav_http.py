"""The nav brain through the real server: `cerebra-brain --backend nav` on loopback."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from brain_testutil import Brain, scene, start_brain, stop_brain
from nav_scenes import Circle, context_v2, room, sweep

from cerebra.brain.nav.context import Pose
from cerebra.testsupport.cli import expect_exit_2

SHAPES = [*room(), Circle(1.1, 0.0, 0.1)]


@pytest.fixture(scope="module")
def nav_brain() -> Iterator[Brain]:
    b = start_brain("--backend", "nav")
    yield b
    stop_brain(b)


def act(brain: Brain, yaw: float, stamp: float, width: float = 0) -> dict[str, object]:
    pose = Pose(0.0, 0.0, yaw)
    resp = brain.act(image=scene(width=width), sensor_context=context_v2(pose, sweep(pose, SHAPES), stamp))
    assert resp.status_code == 200, resp.text
    body: dict[str, object] = resp.json()
    return body


def test_health_names_the_backend_and_one_worker(nav_brain: Brain) -> None:
    health = nav_brain.client.get("/health").json()
    assert health["backend"] == "nav"
    assert health["workers"] == 1


def test_several_workers_are_refused() -> None:
    expect_exit_2("cerebra-brain", ["--backend", "nav", "--port", "0"], env={"BRAIN_WORKERS": "2"},
                  must_say=["BRAIN_WORKERS", "episode state"])


def test_answers_a_chunk_and_keeps_episode_state_until_reset(nav_brain: Brain) -> None:
    assert nav_brain.client.post("/reset").status_code == 200
    first = act(nav_brain, 0.0, 0.0)
    assert isinstance(first["actions"], list) and len(first["actions"]) >= 10
    assert first["action_dt_s"] == pytest.approx(0.1)
    assert str(first["raw"]).startswith("look_round: turned 0.0")
    assert str(act(nav_brain, 1.0, 0.5)["raw"]).startswith("look_round: turned 1.0")   # it remembers
    assert nav_brain.client.post("/reset").status_code == 200
    assert str(act(nav_brain, 2.0, 1.0)["raw"]).startswith("look_round: turned 0.0")   # a new episode


def test_target_in_view_is_approached_by_the_servo(nav_brain: Brain) -> None:
    nav_brain.client.post("/reset")
    body = act(nav_brain, 0.0, 0.0, width=56)
    assert str(body["raw"]).startswith("servo")
    action = body["action"]
    assert isinstance(action, dict) and action["linear_x"] > 0


def test_answer_carries_the_debug_map(nav_brain: Brain) -> None:
    nav_brain.client.post("/reset")
    debug = act(nav_brain, 0.0, 0.0).get("debug")
    assert isinstance(debug, dict) and debug["mode"] == "look_round" and debug["map"]["png_b64"]


def test_old_cerebellum_context_gets_the_rule_answer_and_one_log_line(nav_brain: Brain) -> None:
    old = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 2.0}}
    answers = [nav_brain.act(image=scene(cx=230, width=30), sensor_context=old) for _ in range(2)]
    assert all(r.status_code == 200 for r in answers)
    assert answers[0].json()["raw"] == answers[1].json()["raw"]
    assert answers[0].json()["action"]["angular_z"] < 0      # the servo turns toward the target on the right
    deadline = time.monotonic() + 5
    while "version 2" not in nav_brain.stderr() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert nav_brain.stderr().count("no sensor_context version 2") == 1
