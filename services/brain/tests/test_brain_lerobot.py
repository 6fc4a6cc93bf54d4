"""lerobot backend: a tiny ACT trained for a few steps on a tiny local LeRobotDataset, served through /act."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from brain_testutil import jpeg_b64, scene

from cerebra.testsupport.cli import expect_exit_2
from cerebra.testsupport.modelcache import cached_model

pytestmark = pytest.mark.slow
OFFLINE = {"HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}


@pytest.fixture(scope="module")
def act_policy() -> Path:
    pytest.importorskip("lerobot")
    os.environ.update(OFFLINE)
    from brain_tinymodels import tiny_act_policy

    return cached_model(tiny_act_policy)   # trained once, then reused while its code and libraries stay


def start_fails(*args: str, must_say: list[str]) -> None:
    expect_exit_2("cerebra-brain", ["--host", "127.0.0.1", "--port", "0", *args], env=OFFLINE, timeout_s=120,
                  must_say=must_say)


SCAN = {"ok": True, "front_min_m": 1.2, "left_min_m": 0.8, "right_min_m": 2.0, "global_min_m": 0.8}


def with_training_dataset(policy: Path, dest: Path, cerebra: dict) -> Path:
    """A copy of the checkpoint whose train_config.json names a dataset stamped by `cerebra record`."""
    shutil.copytree(policy, dest)
    root = dest.parent / f"{dest.name}-dataset"
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps({"fps": 10, "cerebra": cerebra}))
    (dest / "train_config.json").write_text(json.dumps({"dataset": {"repo_id": "cerebra/tiny", "root": str(root)}}))
    return dest


def test_act_policy_returns_a_chunk(act_policy, brain_factory):
    brain = brain_factory("--backend", "lerobot", "--lerobot-policy-path", str(act_policy), env=OFFLINE,
                          ready_timeout_s=240)
    r = brain.act("go to the white cylinder", image=scene(cx=60), sensor_context={"source": "laser_scan", "scan": SCAN})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["model"].startswith("lerobot:act")
    assert len(body["actions"]) == 5 and body["action_dt_s"] == pytest.approx(0.1)
    assert body["action"] == body["actions"][0]
    assert "state_defaults" not in body
    for a in body["actions"]:
        assert abs(a["linear_x"]) <= 5.5 and abs(a["angular_z"]) <= 2.5
    health = brain.client.get("/health").json()
    assert health["ready"] and health["policy_type"] == "act" and health["device"] == "cpu"
    assert brain.client.post("/reset").status_code == 200
    assert "cerebra_brain_model_load_seconds{backend=\"lerobot\"}" in brain.client.get("/metrics").text
    # Made-up state is never served: a missing or non-finite value is a 422 naming the key.
    cases = [(None, "'front_min_m'"), ({"scan": {**SCAN, "right_min_m": None}}, "'right_min_m'"),
             ({"scan": {**SCAN, "left_min_m": float("nan")}}, "'left_min_m'"),
             ({"scan": {**SCAN, "global_min_m": "far"}}, "'global_min_m'"),
             ({"scan": {**SCAN, "front_deg": 20.0}}, "LEROBOT_SCAN_FRONT_DEG"),
             ({"scan": {"ok": False, "reason": "scan contains NaN"}}, "scan contains NaN")]
    for ctx, needle in cases:
        body = {"instruction": "go", "image_b64": jpeg_b64(scene()), "sensor_context": ctx}
        r = brain.client.post("/act", content=json.dumps(body), headers={"content-type": "application/json"})
        assert r.status_code == 422 and needle in r.json()["detail"], (ctx, r.text)   # NaN: Python's JSON
    same_widths = {"scan": {**SCAN, "front_deg": 15.0, "side_deg": 20.0}}
    assert brain.act("go", image=scene(), sensor_context=same_widths).status_code == 200


def test_state_defaults_are_opt_in_counted_and_named(act_policy, tmp_path, brain_factory):
    """LEROBOT_STATE_DEFAULTS fills what a request lacks; each use is in the answer and in a counter. The
    state names come from the training dataset (LEROBOT_STATE_NAMES unset)."""
    names = ["front_min_m", "left_min_m", "right_min_m", "lidar_far"]
    policy = with_training_dataset(act_policy, tmp_path / "ckpt", {"scan_front_deg": 15.0, "scan_side_deg": 20.0,
                                                                   "state_names": names})
    brain = brain_factory("--backend", "lerobot", "--lerobot-policy-path", str(policy),
                          env={**OFFLINE, "LEROBOT_STATE_DEFAULTS": "lidar_far=3.5, right_min_m=3.5"},
                          ready_timeout_s=240)
    health = brain.client.get("/health").json()
    assert health["state_names"] == names and health["state_defaults"] == {"lidar_far": 3.5, "right_min_m": 3.5}
    text = brain.client.get("/metrics").text
    assert 'cerebra_brain_state_defaults_total{backend="lerobot",key="lidar_far"} 0.0' in text
    r = brain.act("go", image=scene(), sensor_context={"scan": {"front_min_m": 1.0, "left_min_m": 1.0}})
    assert r.status_code == 200, r.text
    assert sorted(r.json()["state_defaults"]) == ["lidar_far", "right_min_m"]
    r = brain.act("go", image=scene(), sensor_context={"scan": {**SCAN, "lidar_far": 2.0}})
    assert r.status_code == 200 and "state_defaults" not in r.json()
    r = brain.act("go", image=scene(), sensor_context={"scan": {"right_min_m": 1.0}})
    assert r.status_code == 422 and "'front_min_m'" in r.json()["detail"]   # no default for it
    text = brain.client.get("/metrics").text
    assert 'cerebra_brain_state_defaults_total{backend="lerobot",key="lidar_far"} 1.0' in text
    assert 'cerebra_brain_state_defaults_total{backend="lerobot",key="right_min_m"} 1.0' in text


def test_sector_widths_other_than_the_training_data_fail_at_start_up(act_policy, tmp_path):
    policy = with_training_dataset(act_policy, tmp_path / "ckpt", {"scan_front_deg": 30.0, "scan_side_deg": 20.0,
                                                                   "state_names": list(SCAN)[1:]})
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(policy),
                must_say=["LEROBOT_SCAN_FRONT_DEG = 15", "scan_front_deg = 30"])
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(policy), "--lerobot-scan-front-deg", "30",
                "--lerobot-scan-side-deg", "25", must_say=["LEROBOT_SCAN_SIDE_DEG = 25", "scan_side_deg = 20"])


def test_bad_state_defaults_fail_at_start_up(act_policy):
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(act_policy), "--lerobot-state-defaults",
                "front_min_m=far", must_say=["LEROBOT_STATE_DEFAULTS", "'front_min_m=far'"])


def test_missing_policy_path_fails_at_start_up(tmp_path):
    for path in [str(tmp_path / "nope"), "", str(tmp_path)]:
        start_fails("--backend", "lerobot", "--lerobot-policy-path", path, must_say=["LEROBOT_POLICY_PATH"])


def test_policy_whose_action_is_not_a_twist_fails_at_start_up(act_policy, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(act_policy, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["output_features"]["action"]["shape"] = [7]
    (bad / "config.json").write_text(json.dumps(cfg))
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(bad), must_say=["2-D", "[7]"])


def test_policy_without_image_input_fails_at_start_up(act_policy, tmp_path):
    bad = tmp_path / "noimg"
    shutil.copytree(act_policy, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["input_features"] = {k: v for k, v in cfg["input_features"].items() if v["type"] != "VISUAL"}
    (bad / "config.json").write_text(json.dumps(cfg))
    start_fails("--backend", "lerobot", "--lerobot-policy-path", str(bad), must_say=["image"])
