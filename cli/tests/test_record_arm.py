"""`cerebra record --scenario lift` end to end: a real lockstep arm sim (robosuite Panda), the scripted
expert, a LeRobotDataset v3 on disk with the source system's feature names."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cerebra.cli.procs import sim_process

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
CAMS = ("observation.images.camera1", "observation.images.camera2")


def record(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cerebra.cli.main", "record", "--no-progress", *args],
                          capture_output=True, text=True, timeout=timeout, env=ENV)


def summary(proc: subprocess.CompletedProcess[str]) -> dict[str, Any]:
    assert proc.returncode == 0, proc.stderr[-3000:]
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


@pytest.fixture(scope="module")
def arm_sim() -> Iterator[str]:
    svc, addr, _ = sim_process(clock="lockstep", scenario="lift")
    svc.start().wait_ready(240)
    try:
        yield addr
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def recorded(arm_sim: str, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("arm") / "lift"
    proc = record("--scenario", "lift", "--episodes", "2", "--seed", "0", "--out", str(out),
                  "--image-size", "64x64", "--sim-addr", arm_sim)
    return out, summary(proc)


def load(out: Path) -> Any:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset("cerebra/lift_expert", root=out, video_backend="pyav")


def test_lift_dataset_has_the_source_features(recorded: tuple[Path, dict[str, Any]]) -> None:
    from cerebra.common.arm import ARM

    out, summ = recorded
    assert summ["episodes"] == 2 and summ["fps"] == 20 and summ["image_size"] == [64, 64]
    ds = load(out)
    assert ds.meta.total_episodes == 2 and ds.fps == 20
    assert ds.meta.info["codebase_version"].startswith("v3")
    feats = ds.meta.features
    for key in CAMS:
        assert tuple(feats[key]["shape"]) == (64, 64, 3) and feats[key]["dtype"] == "image"
    assert tuple(feats["observation.state"]["shape"]) == (9,)
    assert feats["observation.state"]["names"] == list(ARM.state_names)
    assert tuple(feats["action"]["shape"]) == (7,) and feats["action"]["names"] == list(ARM.action_names)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["cerebra"]["cameras"] == {CAMS[0]: "agentview", CAMS[1]: "robot0_eye_in_hand"}
    frame = ds[0]
    assert tuple(frame[CAMS[0]].shape) == (3, 64, 64) and frame["task"] == "lift the cube"
    assert set(ds.meta.tasks.index) == {"lift the cube"}
    actions = np.asarray(ds.hf_dataset["action"], dtype=np.float64)
    assert np.abs(actions).max() <= 1.0 + 1e-6
    assert actions[:, 6].min() == -1.0 and actions[:, 6].max() == 1.0, "the gripper opens and closes"
    states = np.asarray(ds.hf_dataset["observation.state"], dtype=np.float64)
    assert np.isfinite(states).all()
    # every episode ends with the end effector lifted (the cube 4 cm above the table) from its lowest point
    lengths = [int(ds.meta.episodes[i]["length"]) for i in range(2)]
    ends = np.cumsum(lengths)
    for start, end in zip(ends - lengths, ends, strict=True):
        z = states[start:end, 2]
        assert z[-1] > ARM.table_height_m + 0.04 and z[-1] > z.min() + 0.02


def test_images_are_the_sims_frames_upright(recorded: tuple[Path, dict[str, Any]], arm_sim: str) -> None:
    from cerebra.cli.arm_record import reset_arm
    from cerebra.cli.features import decode_image
    from cerebra.cli.stackclient import StackClient

    out, _ = recorded
    ds = load(out)
    client = StackClient(arm_sim)
    try:
        client.watch_observations(omit_image=False)
        _, first = reset_arm(client, "lift", 0)  # same seed -> the same first observation
    finally:
        client.close()
    frames = {f.name: f for f in first.frames}
    for key, cam in zip(CAMS, ("agentview", "robot0_eye_in_hand"), strict=True):
        stored = (ds[0][key].permute(1, 2, 0).numpy() * 255.0).round().astype(np.int16)
        sim = decode_image(frames[cam].jpeg, (64, 64)).astype(np.int16)
        upright = np.abs(stored - sim).mean()
        flipped = np.abs(stored - sim[::-1]).mean()
        assert upright <= 1.0, f"{key}: the stored image differs from the sim's frame"
        assert flipped > 5 * max(upright, 1.0), f"{key}: the frame is not distinguishable from its flip"
    state = np.asarray(ds[0]["observation.state"], dtype=np.float64)
    assert np.allclose(state, np.asarray(first.state.values), atol=1e-5)


def test_resume_adds_episodes(recorded: tuple[Path, dict[str, Any]], arm_sim: str) -> None:
    out, _ = recorded
    side = json.loads((out / "cerebra_record.json").read_text())
    before = set(side["kept"]) | set(side["rejected"])
    proc = record("--scenario", "lift", "--episodes", "3", "--seed", "0", "--out", str(out),
                  "--image-size", "64x64", "--sim-addr", arm_sim)
    summ = summary(proc)
    assert summ["episodes"] == 3 and summ["new_frames"] > 0
    ds = load(out)
    assert ds.meta.total_episodes == 3
    side = json.loads((out / "cerebra_record.json").read_text())
    assert len(side["kept"]) == 3 and before <= set(side["kept"]) | set(side["rejected"])
    # recording at another image size into the same dataset is refused, and says why
    proc = record("--scenario", "lift", "--episodes", "4", "--out", str(out), "--image-size", "32x32",
                  "--sim-addr", arm_sim)
    assert proc.returncode == 2 and "was recorded with" in proc.stderr


def test_a_mobile_sim_is_refused_for_an_arm_scenario(tmp_path: Path) -> None:
    svc, addr, _ = sim_process(clock="lockstep")
    svc.start().wait_ready(240)
    try:
        proc = record("--scenario", "lift", "--episodes", "1", "--out", str(tmp_path / "x"), "--sim-addr", addr)
    finally:
        svc.stop()
    assert proc.returncode == 2 and "not an arm" in proc.stderr


@pytest.mark.slow
def test_a_tiny_act_trains_on_the_arm_dataset(recorded: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    """The documented CPU recipe (docs/training.md, arm section), shrunk to two steps, writes a checkpoint."""
    out, _ = recorded
    train = Path(sys.executable).with_name("lerobot-train")
    run_dir = tmp_path / "act"
    proc = subprocess.run([str(train), "--dataset.repo_id=cerebra/lift_expert", f"--dataset.root={out}",
                           "--dataset.video_backend=pyav", "--policy.type=act",
                           "--policy.pretrained_backbone_weights=null", "--policy.device=cpu",
                           "--policy.push_to_hub=false", "--policy.chunk_size=10", "--policy.n_action_steps=10",
                           "--policy.dim_model=64", "--policy.dim_feedforward=128", "--policy.n_decoder_layers=1",
                           "--policy.n_encoder_layers=1", "--policy.use_vae=false", "--steps=2", "--batch_size=2",
                           "--num_workers=0", "--save_freq=2", "--wandb.enable=false", "--env_eval_freq=0",
                           f"--output_dir={run_dir}"],
                          capture_output=True, text=True, timeout=900, env=ENV, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    model = run_dir / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((model / "config.json").read_text())
    assert config["type"] == "act"
    assert set(config["input_features"]) >= {*CAMS, "observation.state"}
    assert config["output_features"]["action"]["shape"] == [7]


def test_stack_records_with_its_task(arm_sim: str, tmp_path: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out = tmp_path / "stack"
    summ = summary(record("--scenario", "stack", "--episodes", "1", "--out", str(out), "--image-size", "32x32",
                          "--sim-addr", arm_sim))
    assert summ["episodes"] == 1 and summ["scenario"] == "stack"
    ds = LeRobotDataset("cerebra/stack_expert", root=out, video_backend="pyav")
    assert ds.meta.total_episodes == 1 and ds[0]["task"] == "stack the red cube on the green cube"
    assert tuple(ds.meta.features[CAMS[1]]["shape"]) == (32, 32, 3)
