"""lerobot backend: a tiny ACT trained for a few steps on a tiny local LeRobotDataset, served through /act."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from brain_testutil import BRAIN, scene

pytestmark = pytest.mark.slow
OFFLINE = {"HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}


@pytest.fixture(scope="module")
def act_policy(tmp_path_factory) -> Path:
    pytest.importorskip("lerobot")
    os.environ.update(OFFLINE)
    from brain_tinymodels import tiny_act_policy

    work = tmp_path_factory.mktemp("lerobot")
    return tiny_act_policy(work / "policy", work)


def start_fails(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([BRAIN, "--host", "127.0.0.1", "--port", "0", *args], capture_output=True, text=True,
                          timeout=120, env={**os.environ, **OFFLINE})


def test_act_policy_returns_a_chunk(act_policy, brain_factory):
    brain = brain_factory("--backend", "lerobot", "--lerobot-policy-path", str(act_policy), env=OFFLINE,
                          ready_timeout_s=240)
    ctx = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 1.2, "left_min_m": 0.8,
                                             "right_min_m": None, "global_min_m": 0.8}}
    r = brain.act("go to the white cylinder", image=scene(cx=60), sensor_context=ctx)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["model"].startswith("lerobot:act")
    assert len(body["actions"]) == 5 and body["action_dt_s"] == pytest.approx(0.1)
    assert body["action"] == body["actions"][0]
    for a in body["actions"]:
        assert abs(a["linear_x"]) <= 5.5 and abs(a["angular_z"]) <= 2.5
    health = brain.client.get("/health").json()
    assert health["ready"] and health["policy_type"] == "act" and health["device"] == "cpu"
    assert brain.client.post("/reset").status_code == 200
    assert brain.act("go", image=scene()).status_code == 200  # no sensor_context: state from defaults
    assert "cerebra_brain_model_load_seconds{backend=\"lerobot\"}" in brain.client.get("/metrics").text


def test_missing_policy_path_fails_at_start_up(tmp_path):
    for path in [str(tmp_path / "nope"), "", str(tmp_path)]:
        proc = start_fails("--backend", "lerobot", "--lerobot-policy-path", path)
        assert proc.returncode == 2, proc.stderr
        assert "LEROBOT_POLICY_PATH" in proc.stderr


def test_policy_whose_action_is_not_a_twist_fails_at_start_up(act_policy, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(act_policy, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["output_features"]["action"]["shape"] = [7]
    (bad / "config.json").write_text(json.dumps(cfg))
    proc = start_fails("--backend", "lerobot", "--lerobot-policy-path", str(bad))
    assert proc.returncode == 2 and "2-D" in proc.stderr and "[7]" in proc.stderr


def test_policy_without_image_input_fails_at_start_up(act_policy, tmp_path):
    bad = tmp_path / "noimg"
    shutil.copytree(act_policy, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["input_features"] = {k: v for k, v in cfg["input_features"].items() if v["type"] != "VISUAL"}
    (bad / "config.json").write_text(json.dumps(cfg))
    proc = start_fails("--backend", "lerobot", "--lerobot-policy-path", str(bad))
    assert proc.returncode == 2 and "image" in proc.stderr
