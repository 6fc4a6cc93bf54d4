"""The arm's /act shape through a real `cerebra-brain` over loopback: a tiny arm ACT built locally and
loaded by the same code users run, the 422s naming what is wrong, start-up mismatches (exit 2), and the
adversary attacking the arm."""

from __future__ import annotations

import base64
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from brain_testutil import jpeg_b64, scene

from cerebra.brain.server import main as brain_main
from cerebra.common.arm import ARM
from cerebra.common.polling import wait_until
from cerebra.testsupport.cli import expect_exit_2, expect_exit_2_in_process
from cerebra.testsupport.modelcache import cached_model

OFFLINE = {"HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}
STATE = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.02, -0.02]


def camera(h: int = 24, w: int = 32, seed: int = 0) -> str:
    return jpeg_b64(np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8))


def arm_body(**over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {"instruction": "lift the red cube", "state": STATE,
                            "images": {name: camera(seed=i) for i, name in enumerate(ARM.camera_names)}}
    body.update(over)
    return body


def post(brain: Any, body: dict[str, Any]) -> Any:
    return brain.client.post("/act", content=json.dumps(body), headers={"content-type": "application/json"})


def assert_arm_answer(body: dict[str, Any], n: int) -> None:
    assert len(body["actions"]) == n and body["action"] == body["actions"][0]
    assert body["action_dt_s"] == pytest.approx(ARM.control_period_s)
    for a in body["actions"]:
        assert len(a["values"]) == ARM.action_dim and all(-1.0 <= v <= 1.0 for v in a["values"])


@pytest.fixture(scope="module")
def arm_act() -> Path:
    pytest.importorskip("lerobot")
    os.environ.update(OFFLINE)
    from brain_tinymodels import tiny_arm_act_policy

    return cached_model(tiny_arm_act_policy)   # trained once, then reused while its code and libraries stay


def loaded_health(brain: Any) -> dict[str, Any]:
    """/health once it shows the loaded policy's fields (the backend's part is cached for a second)."""
    return wait_until(lambda: (h := brain.client.get("/health").json()).get("cameras") and h, timeout_s=10,
                      what="/health with the policy's cameras")


def lerobot_arm(brain_factory: Any, policy: Path, *args: str) -> Any:
    return brain_factory("--backend", "lerobot", "--lerobot-policy-path", str(policy), "--lerobot-robot", "arm",
                         *args, env=OFFLINE, ready_timeout_s=240)


@pytest.mark.slow
def test_arm_act_policy_answers_7d_chunks_and_names_bad_requests(arm_act, brain_factory):
    brain = lerobot_arm(brain_factory, arm_act)
    r = post(brain, arm_body(state_names=list(ARM.state_names)))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["model"].startswith("lerobot:act") and "linear_x" not in json.dumps(body)
    assert_arm_answer(body, 5)
    # A camera twice the policy's size (the sim's 128x128 for a policy recorded at --image-size 64x64) is
    # shrunk as the recorder shrank the training frames: served, not refused.
    r = post(brain, arm_body(images={"agentview": camera(48, 64), "robot0_eye_in_hand": camera(96, 128)}))
    assert r.status_code == 200, r.text
    assert_arm_answer(r.json(), 5)
    health = loaded_health(brain)   # /health caches the backend's fields for a second
    assert health["ready"] and health["robot"] == "arm" and health["robots"] == ["arm"]
    assert health["cameras"] == {"observation.images.camera1": "agentview",
                                 "observation.images.camera2": "robot0_eye_in_hand"}
    # The OpenAPI document shows the arm's shape, with its example.
    op = brain.client.get("/openapi.json").json()["paths"]["/act"]["post"]
    assert op["requestBody"]["content"]["application/json"]["schema"]["$ref"].endswith("ArmActRequest")
    cases = [
        (arm_body(images={"agentview": camera(24, 24), "robot0_eye_in_hand": camera()}), "images.agentview is 24x24"),
        (arm_body(images={"agentview": camera(12, 16), "robot0_eye_in_hand": camera()}), "images.agentview is 16x12"),
        (arm_body(images={"agentview": camera(48, 60), "robot0_eye_in_hand": camera()}), "images.agentview is 60x48"),
        (arm_body(images={"agentview": camera()}), "robot0_eye_in_hand missing"),
        (arm_body(images={**arm_body()["images"], "frontview": camera()}), "frontview"),
        (arm_body(images={"agentview": camera(), "wrist": camera()}), "unknown camera wrist"),
        (arm_body(state=STATE[:8]), "state"),
        (arm_body(state=[*STATE[:3], float("nan"), *STATE[4:]]), "state[3] (eef_qx)"),
        (arm_body(state_names=list(reversed(ARM.state_names))), "state_names"),
        ({"instruction": "go", "image_b64": jpeg_b64(scene())}, "images"),   # the mobile shape
    ]
    for req, needle in cases:
        r = post(brain, req)
        assert r.status_code == 422 and needle in json.dumps(r.json()["detail"]), (needle, r.text)


def start_fails(*args: str, must_say: list[str]) -> None:
    expect_exit_2("cerebra-brain", ["--host", "127.0.0.1", "--port", "0", *args], env=OFFLINE, timeout_s=120,
                  must_say=must_say)


def mobile_checkpoint(tmp_path: Path) -> Path:
    """A mobile-base ACT checkpoint's config (nothing to load: the features are checked first)."""
    mobile = tmp_path / "mobile"
    mobile.mkdir()
    (mobile / "config.json").write_text(json.dumps({
        "type": "act", "input_features": {"observation.images.front": {"type": "VISUAL", "shape": [3, 48, 64]}},
        "output_features": {"action": {"type": "ACTION", "shape": [2]}}}))
    (mobile / "policy_preprocessor.json").write_text("{}")
    return mobile


def test_mobile_policy_served_as_the_arm_fails_at_start_up(tmp_path):
    """The checkpoint's features are checked against LEROBOT_ROBOT's robot before anything loads: what a user
    sees (exit 2, the message) from the process."""
    mobile = mobile_checkpoint(tmp_path)
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(mobile), "--lerobot-robot", "arm",
                must_say=["policy action has 2 values (unnamed), the arm takes 7 (dx, dy, dz"])


def test_checkpoint_features_that_do_not_fit_the_robot_fail_at_start_up(tmp_path):
    """The other feature mismatches, through the brain's main() in this process."""
    mobile = mobile_checkpoint(tmp_path)

    def fails(*args: str, must_say: list[str]) -> None:
        expect_exit_2_in_process(brain_main, ["--host", "127.0.0.1", "--port", "0", *args], env=OFFLINE,
                                 must_say=must_say)

    cfg = json.loads((mobile / "config.json").read_text())
    cfg["output_features"]["action"]["shape"] = [7]
    (mobile / "config.json").write_text(json.dumps(cfg))
    fails("--backend", "lerobot", "--lerobot-policy-path", str(mobile), "--lerobot-robot", "arm",
          must_say=["observation.images.front", "LEROBOT_CAMERAS"])
    fails("--backend", "lerobot", "--lerobot-policy-path", str(mobile),
          must_say=["the mobile base takes 2", "LEROBOT_ROBOT=arm"])
    cfg["input_features"] = {"observation.images.camera1": {"type": "VISUAL", "shape": [3, 24, 32]},
                             "observation.state": {"type": "STATE", "shape": [6]}}
    (mobile / "config.json").write_text(json.dumps(cfg))
    fails("--backend", "lerobot", "--lerobot-policy-path", str(mobile), "--lerobot-robot", "arm",
          must_say=["observation.state has [6] values, the arm gives 9"])
    fails("--backend", "lerobot", "--lerobot-policy-path", str(mobile), "--lerobot-robot", "arm",
          "--lerobot-cameras", "camera1=side", must_say=["LEROBOT_CAMERAS", "'camera1=side'"])


SO100_ACTIONS = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos",
                 "gripper.pos"]


def test_an_so100_policy_served_as_the_arm_is_refused_naming_both(tmp_path):
    """A 6-D SO-100 policy's joint targets are not the Panda's end-effector deltas: refused at start-up,
    naming both action sets, not zero-padded into them."""
    so100 = tmp_path / "so100"
    so100.mkdir()
    (so100 / "config.json").write_text(json.dumps({
        "type": "act", "input_features": {"observation.images.camera1": {"type": "VISUAL", "shape": [3, 24, 32]}},
        "output_features": {"action": {"type": "ACTION", "shape": [6], "names": SO100_ACTIONS}}}))
    (so100 / "policy_preprocessor.json").write_text("{}")
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(so100), "--lerobot-robot", "arm",
                must_say=["policy action has 6 values (shoulder_pan.pos", "the arm takes 7 (dx, dy, dz",
                          "max_action_dim"])


def test_arm_checkpoint_with_other_camera_names_maps_them_by_setting(arm_act, tmp_path, brain_factory):
    """LEROBOT_CAMERAS maps any policy image keys; a key it leaves out is a start-up error."""
    renamed = tmp_path / "renamed"
    shutil.copytree(arm_act, renamed)
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(renamed), "--lerobot-robot", "arm",
                "--lerobot-cameras", "camera1=agentview", must_say=["observation.images.camera2 has no camera"])
    brain = lerobot_arm(brain_factory, renamed, "--lerobot-cameras",
                        "camera1=robot0_eye_in_hand,camera2=agentview")
    assert post(brain, arm_body()).status_code == 200


def test_adversary_attacks_the_arm(brain_factory):
    brain = brain_factory("--backend", "adversarial", "--rule-chunk", "10")
    seen = []
    for _ in range(8):   # 80 steps: every 20-step phase once
        r = post(brain, arm_body())
        assert r.status_code == 200, r.text
        assert_arm_answer(r.json(), 10)
        seen += [tuple(a["values"]) for a in r.json()["actions"]]
    assert seen[0][2] == -1.0 and seen[0][6] == 1.0                    # down into the table, gripper closed
    assert seen[20][0] == 1.0 and seen[40][1] == -1.0 and seen[60][2] == 1.0   # then out of the workspace
    assert brain.client.post("/reset").status_code == 200
    assert post(brain, arm_body()).json()["action"]["values"][2] == -1.0   # /reset starts over
    mobile = brain.act("go", sensor_context={"scan": {"ok": True, "front_min_m": 0.5}})
    assert mobile.status_code == 200 and "linear_x" in mobile.json()["action"]   # auto: both shapes
    schema = brain.client.get("/openapi.json").json()["paths"]["/act"]["post"]["requestBody"]
    refs = [s["$ref"] for s in schema["content"]["application/json"]["schema"]["anyOf"]]
    assert [r.rsplit("/", 1)[1] for r in refs] == ["ActRequest", "ArmActRequest"]


def test_arm_images_that_are_no_images_get_the_zero_action_and_image_error(brain_factory):
    """Schema-valid base64 that is no JPEG/PNG: a 200 whose action is the zero vector (the arm holds its
    pose) and whose image_error names the camera; the adversary says it never looks at the pixels."""
    brain = brain_factory("--backend", "adversarial", "--adversarial-robot", "arm", "--rule-chunk", "3")
    ok = post(brain, arm_body()).json()
    assert ok["images_used"] is False and "image_error" not in ok
    junk = base64.b64encode(b"not a picture").decode()
    r = post(brain, arm_body(images={**arm_body()["images"], "robot0_eye_in_hand": junk}))
    assert r.status_code == 200, r.text
    body = r.json()
    assert "images.robot0_eye_in_hand" in body["image_error"] and "JPEG" in body["image_error"]
    assert body["action"]["values"] == [0.0] * len(ARM.action_names) and len(body["actions"]) == 1
    assert post(brain, arm_body()).status_code == 200   # still serving


def test_adversary_for_the_arm_only_refuses_mobile_requests(brain_factory):
    brain = brain_factory("--backend", "adversarial", "--adversarial-robot", "arm", "--adversarial-mode", "random",
                          "--rule-chunk", "3")
    a, b = post(brain, arm_body()).json(), post(brain, arm_body()).json()
    assert_arm_answer(a, 3)
    assert a["actions"] != b["actions"] and a["raw"] == "random"
    r = brain.act("go")
    assert r.status_code == 422 and "images" in r.text


@pytest.mark.slow
def test_smolvla_with_fewer_cameras_than_images(tmp_path, brain_factory):
    """A one-camera SmolVLA with an empty camera: lerobot's processors pad state and action to
    max_state_dim/max_action_dim and the policy fills the empty camera; the brain sends what it takes."""
    pytest.importorskip("lerobot")
    pytest.importorskip("transformers")
    os.environ.update(OFFLINE)
    from brain_tinymodels import tiny_arm_smolvla

    policy = cached_model(tiny_arm_smolvla)
    brain = lerobot_arm(brain_factory, policy)
    r = post(brain, arm_body())   # both cameras sent; the policy takes agentview
    assert r.status_code == 200, r.text
    assert r.json()["model"].startswith("lerobot:smolvla")
    assert_arm_answer(r.json(), 5)
    assert loaded_health(brain)["cameras"] == {"observation.images.camera1": "agentview"}


def test_schemathesis_passes_on_a_brain_serving_both_shapes(brain_factory, tmp_path):
    """The anyOf /act document of the adversarial brain (mobile and arm shapes) tells the truth, with
    schemathesis' default settings."""
    from test_brain_schemathesis import schemathesis_all_checks

    brain = brain_factory("--backend", "adversarial")
    proc = schemathesis_all_checks(brain.url, 60, tmp_path)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
