"""`cerebra record` end to end: a real lockstep cerebra-sim, the expert, a LeRobotDataset v3 on disk."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def record(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cerebra.cli.main", "record", "--no-progress", *args],
                          capture_output=True, text=True, timeout=timeout, env=ENV)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("rec") / "stage1"
    proc = record("--scenario", "stage1", "--episodes", "2", "--seed", "0", "--out", str(out), "--image-size", "64x48")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads(proc.stdout.strip().splitlines()[-1])


def test_record_writes_a_lerobot_dataset(recorded: tuple[Path, dict]) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out, summary = recorded
    assert summary["episodes"] == 2 and summary["fps"] == 10
    ds = LeRobotDataset("cerebra/stage1_expert", root=out, video_backend="pyav")
    assert ds.meta.total_episodes == 2 and ds.fps == 10
    assert ds.meta.info["codebase_version"].startswith("v3")
    feats = ds.meta.features
    assert tuple(feats["observation.images.front"]["shape"]) == (48, 64, 3)
    assert feats["observation.state"]["names"] == ["odom_v", "odom_omega", "front_min_m", "left_min_m",
                                                    "right_min_m", "global_min_m"]
    assert tuple(feats["action"]["shape"]) == (2,)
    # what a policy trained on it must match when serving: the scan sectors and the state's names
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["cerebra"] == {"scan_front_deg": 15.0, "scan_side_deg": 20.0,
                               "state_names": feats["observation.state"]["names"]}
    side = json.loads((out / "cerebra_record.json").read_text())
    assert side["scan_front_deg"] == 15.0 and side["scan_side_deg"] == 20.0
    frame = ds[0]
    assert tuple(frame["observation.images.front"].shape) == (3, 48, 64)
    assert frame["task"] and "cylinder" in frame["task"]
    actions = np.asarray(ds.hf_dataset["action"], dtype=np.float64)
    states = np.asarray(ds.hf_dataset["observation.state"], dtype=np.float64)
    assert np.isfinite(states).all() and (states[:, 2:] <= 3.5 + 1e-6).all()
    # within the cerebellum's limits, and the robot ends every episode stopped
    assert np.abs(actions[:, 0]).max() <= 0.26 + 1e-6 and np.abs(actions[:, 1]).max() <= 1.82 + 1e-6
    assert actions[:, 0].max() > 0.2, "the expert should drive at near full speed somewhere"
    ends = np.cumsum([int(ds.meta.episodes[i]["length"]) for i in range(2)]) - 1
    assert np.allclose(actions[ends], 0.0)
    # the last frames see the target close ahead (front minimum inside the reach distance)
    assert (states[ends, 2] < 0.6).all()


def test_record_resumes_and_skips_recorded_seeds(recorded: tuple[Path, dict]) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out, _ = recorded
    proc = record("--scenario", "stage1", "--episodes", "3", "--seed", "0", "--out", str(out), "--image-size", "64x48")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == 3
    side = json.loads((out / "cerebra_record.json").read_text())
    assert sorted(side["kept"], key=int) == ["0", "1", "2"]
    ds = LeRobotDataset("cerebra/stage1_expert", root=out, video_backend="pyav")
    assert ds.meta.total_episodes == 3
    # a mismatched resume is refused instead of mixing two layouts in one dataset
    proc = record("--scenario", "stage1", "--episodes", "4", "--out", str(out), "--image-size", "32x24")
    assert proc.returncode == 2 and "recorded with" in proc.stderr
    proc = record("--scenario", "stage1", "--episodes", "4", "--out", str(out), "--image-size", "64x48",
                  "--scan-front-deg", "30")
    assert proc.returncode == 2 and "recorded with" in proc.stderr and "'scan_front_deg': 30.0" in proc.stderr
    proc = record("--scenario", "stage1", "--episodes", "4", "--out", str(out), "--image-size", "64x48",
                  "--search-first")
    assert proc.returncode == 2 and "'search_first': True" in proc.stderr
    assert "cerebra" in json.loads((out / "meta" / "info.json").read_text())  # kept through lerobot's rewrites


def test_record_bad_output_dir_is_a_clear_error(tmp_path: Path) -> None:
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    proc = record("--episodes", "1", "--out", str(a_file))
    assert proc.returncode == 2 and "not a directory" in proc.stderr and "Traceback" not in proc.stderr
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.md").write_text("mine")
    proc = record("--episodes", "1", "--out", str(other))
    assert proc.returncode == 2 and "non-empty directory" in proc.stderr
    assert (other / "notes.md").read_text() == "mine"


def test_expert_labels_need_a_stack_to_relabel(tmp_path: Path) -> None:
    proc = record("--episodes", "1", "--label", "expert", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "--source stack" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists()
