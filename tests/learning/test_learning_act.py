"""Record -> train (LeRobot's own lerobot-train) -> serve (the real cerebra-brain, lerobot backend).

Tiny scale: two expert episodes at 64x48, a few ACT steps on CPU. What a user would notice:
the dataset feeds the policy config LeRobot derives from it, the checkpoint serves /act with an
action chunk, and a bad checkpoint fails when the brain starts, not at the first request.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from cerebra.cli.procs import console_script, free_port

pytestmark = pytest.mark.slow
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "HF_HUB_OFFLINE": "1",
       "WANDB_MODE": "disabled", "TOKENIZERS_PARALLELISM": "false"}
REPO_ID = "cerebra/stage1_expert"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("learn") / "ds"
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.main", "record", "--no-progress", "--scenario", "stage1",
                           "--episodes", "2", "--seed", "0", "--out", str(out), "--image-size", "64x48"],
                          capture_output=True, text=True, timeout=300, env=ENV)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def train_act(dataset: Path, out: Path, steps: int = 3) -> Path:
    """LeRobot's training entry point, offline: no pretrained backbone, no wandb, local root."""
    argv = [console_script("lerobot-train"), f"--dataset.repo_id={REPO_ID}", f"--dataset.root={dataset}",
            "--dataset.video_backend=pyav", "--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false",
            "--policy.pretrained_backbone_weights=null", "--policy.chunk_size=10", "--policy.n_action_steps=10",
            "--policy.dim_model=64", "--policy.dim_feedforward=128", "--policy.n_encoder_layers=1",
            "--policy.n_decoder_layers=1", "--policy.use_vae=false", f"--steps={steps}", "--batch_size=4",
            "--num_workers=0", "--log_freq=1", f"--save_freq={steps}", "--wandb.enable=false", "--env_eval_freq=0",
            f"--output_dir={out}"]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=400, env=ENV)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    assert (ckpt / "model.safetensors").exists() and (ckpt / "config.json").exists()
    return ckpt


@pytest.fixture(scope="module")
def checkpoint(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return train_act(dataset, tmp_path_factory.mktemp("train") / "act")


def test_dataset_features_are_what_the_policy_expects(dataset: Path, checkpoint: Path) -> None:
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.utils.feature_utils import dataset_to_policy_features

    meta = LeRobotDatasetMetadata(REPO_ID, root=dataset)
    feats = dataset_to_policy_features(meta.features)
    assert feats["observation.images.front"].type == FeatureType.VISUAL
    assert tuple(feats["observation.images.front"].shape) == (3, 48, 64)
    assert feats["observation.state"].type == FeatureType.STATE and tuple(feats["observation.state"].shape) == (6,)
    assert feats["action"].type == FeatureType.ACTION and tuple(feats["action"].shape) == (2,)
    cfg = json.loads((checkpoint / "config.json").read_text())
    assert cfg["type"] == "act"
    assert {k: tuple(v["shape"]) for k, v in cfg["input_features"].items()} == {
        "observation.images.front": (3, 48, 64), "observation.state": (6,)}
    assert tuple(cfg["output_features"]["action"]["shape"]) == (2,)


def start_brain(policy_path: str) -> tuple[subprocess.Popen[str], str]:
    port = free_port()
    env = {**ENV, "VLA_BACKEND": "lerobot", "LEROBOT_POLICY_PATH": policy_path, "LEROBOT_DEVICE": "cpu",
           "BRAIN_HOST": "127.0.0.1", "BRAIN_PORT": str(port), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([console_script("cerebra-brain")], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    return proc, f"http://127.0.0.1:{port}"


def wait_ready(proc: subprocess.Popen[str], url: str, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"brain exited {proc.returncode}: {proc.stdout.read()[-3000:] if proc.stdout else ''}")
        try:
            r = httpx.get(f"{url}/health", timeout=2.0)
            if r.status_code == 200 and r.json().get("ready"):
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise AssertionError("brain not ready in time")


def stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def camera_jpeg(dataset: Path) -> str:
    """A real recorded frame, re-encoded at the sim's camera size (the brain resizes to the policy's)."""
    import cv2
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(REPO_ID, root=dataset, video_backend="pyav")
    img = (ds[0]["observation.images.front"].permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    img = cv2.resize(cv2.cvtColor(img, cv2.COLOR_RGB2BGR), (320, 240))
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    return base64.b64encode(buf.tobytes()).decode()


SCAN = {"ok": True, "angle_min": 0.0, "angle_max": 6.2657, "angle_increment": 0.017453, "range_min": 0.12,
        "range_max": 3.5, "ranges_valid_ratio": 1.0, "global_min_m": 0.9, "global_med_m": 1.6, "front_min_m": 1.8,
        "left_min_m": 1.2, "right_min_m": 1.0, "obstacle_front": False, "scan_age_s": 0.0}


def test_checkpoint_serves_act_with_an_action_chunk(dataset: Path, checkpoint: Path) -> None:
    proc, url = start_brain(str(checkpoint))
    try:
        wait_ready(proc, url)
        health = httpx.get(f"{url}/health", timeout=5).json()
        assert health["backend"] == "lerobot"
        body = {"instruction": "go to the white cylinder", "image_b64": camera_jpeg(dataset),
                "sensor_context": {"source": "laser_scan", "scan": SCAN, "odom": {"v": 0.1, "omega": 0.0}}}
        r = httpx.post(f"{url}/act", json=body, timeout=60)
        assert r.status_code == 200, r.text
        out = r.json()
        chunk = out["actions"]
        assert len(chunk) >= 2, "ACT predicts a chunk"
        assert out["action"] == chunk[0]
        assert out["action_dt_s"] == pytest.approx(0.1)
        for a in chunk:
            assert np.isfinite([a["linear_x"], a["angular_z"]]).all()
        # a second request works too (queue or new chunk), and a garbage image gets no decision: the zero
        # action with image_error (docs/CONTRACTS.md: schema-valid base64 is no refusal), never the policy's
        assert httpx.post(f"{url}/act", json=body, timeout=60).status_code == 200
        bad = {**body, "image_b64": base64.b64encode(b"not a jpeg").decode()}
        r = httpx.post(f"{url}/act", json=bad, timeout=60)
        assert r.status_code == 200 and r.json()["image_error"], r.text
        assert r.json()["action"]["linear_x"] == 0.0 and r.json()["action"]["angular_z"] == 0.0
        # a state the policy was trained on but the request lacks is a 422 naming it, never a made-up value
        no_odom = {**body, "sensor_context": {"source": "laser_scan", "scan": SCAN}}
        r = httpx.post(f"{url}/act", json=no_odom, timeout=60)
        assert r.status_code == 422 and "odom" in r.text, r.text
    finally:
        stop(proc)


def brain_start_failure(policy_path: str) -> str:
    proc, _ = start_brain(policy_path)
    try:
        code = proc.wait(240)
    except subprocess.TimeoutExpired:
        stop(proc)
        raise AssertionError("the brain should refuse this checkpoint at start-up") from None
    output = proc.stdout.read() if proc.stdout else ""
    assert code != 0, output
    return output


def test_bad_policy_path_fails_at_brain_start(tmp_path: Path) -> None:
    output = brain_start_failure(str(tmp_path / "no_such_checkpoint"))
    assert "LEROBOT_POLICY_PATH" in output or "lerobot_policy_path" in output, output[-2000:]


def test_mismatched_features_fail_at_brain_start(checkpoint: Path, tmp_path: Path) -> None:
    # a checkpoint for another robot: a 7-D action (an arm) is not a twist
    bad = tmp_path / "arm_policy"
    shutil.copytree(checkpoint, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["output_features"]["action"]["shape"] = [7]
    (bad / "config.json").write_text(json.dumps(cfg))
    output = brain_start_failure(str(bad))
    assert "LEROBOT_POLICY_PATH" in output and "action" in output, output[-2000:]
