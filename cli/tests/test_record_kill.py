"""`cerebra record` killed hard (SIGKILL: no finaliser, no atexit) at five points: every episode finished
before the kill stays in finalised files, a rerun resumes (exit 0) and the dataset loads in LeRobot with
every episode asked for. Four points are reached exactly with `os._exit` at a named step; the fifth is a
real `kill -9` from outside while an episode is being recorded."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cerebra.cli import checkpoint

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
ARGS = ["record", "--no-progress", "--scenario", "stage1", "--seed", "0", "--image-size", "32x24"]
REPO = "cerebra/stage1_expert"

# Runs `cerebra record` with one step replaced by "do it (or not), then die as SIGKILL would".
DRIVER = r'''
import os, sys
point, out = os.environ["KILL_AT"], sys.argv[1]
def die():
    os._exit(137)
def after(cls, name):
    orig = getattr(cls, name)
    def wrapped(self, *a, **k):
        r = orig(self, *a, **k)
        die()
    setattr(cls, name, wrapped)
if point == "data":            # the episode's parquet written, its footer not
    from lerobot.datasets.dataset_writer import DatasetWriter
    after(DatasetWriter, "_save_episode_data")
elif point == "meta":          # data and metadata written, info.json counting it, nothing closed
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    after(LeRobotDatasetMetadata, "save_episode")
elif point in ("finalised", "checkpointed"):
    from cerebra.cli import checkpoint
    orig = checkpoint.save
    def save(root, about=None):
        if about and point == "finalised":
            die()                 # files closed, no checkpoint of them yet
        orig(root, about)
        if about:
            die()                 # checkpoint written, the sidecar not
    checkpoint.save = save
from cerebra.cli.main import main
sys.exit(main(sys.argv[2:]))
'''


def kept(out: Path) -> dict[str, int]:
    return json.loads((out / "cerebra_record.json").read_text())["kept"]


def finished_files_read(out: Path) -> int:
    """Every parquet file of the last checkpoint has its footer (reads whole); how many there are."""
    files = json.loads((out / checkpoint.CHECKPOINT / "files.json").read_text())["files"]
    parquets = [f for f in files if f.endswith(".parquet")]
    for f in parquets:
        pq.read_table(out / f)
    return len(parquets)


def run(out: Path, episodes: int, point: str | None = None) -> subprocess.CompletedProcess[str]:
    argv = [*ARGS, "--episodes", str(episodes), "--out", str(out)]
    if point is None:
        return subprocess.run([sys.executable, "-m", "cerebra.cli.main", *argv], capture_output=True, text=True,
                              timeout=300, env=ENV)
    return subprocess.run([sys.executable, "-c", DRIVER, str(out), *argv], capture_output=True, text=True,
                          timeout=300, env={**ENV, "KILL_AT": point})


def kill_9_during_an_episode(out: Path, episodes: int) -> None:
    """A real SIGKILL from outside, once this run has kept an episode and is into the next."""
    before = len(kept(out))
    proc = subprocess.Popen([sys.executable, "-m", "cerebra.cli.main", *ARGS, "--episodes", str(episodes),
                             "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        deadline = time.monotonic() + 240
        while len(kept(out)) <= before:
            assert proc.poll() is None and time.monotonic() < deadline, "no episode kept before the kill"
            time.sleep(0.05)
        time.sleep(0.5)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)


def test_a_checkpoint_restore_removes_what_came_after_it_and_puts_meta_back(tmp_path: Path) -> None:
    (tmp_path / "meta").mkdir()
    (tmp_path / "data").mkdir()
    (tmp_path / "meta" / "info.json").write_text('{"total_episodes": 1}')
    (tmp_path / "data" / "file-000.parquet").write_bytes(b"episode 0")
    checkpoint.save(tmp_path, {"seed": 4, "episode": 0})
    assert checkpoint.note(tmp_path) == {"seed": 4, "episode": 0}
    (tmp_path / "meta" / "info.json").write_text('{"total_episodes": 2}')
    (tmp_path / "meta" / "episodes").mkdir()
    (tmp_path / "meta" / "episodes" / "file-001.parquet").write_bytes(b"half")
    (tmp_path / "data" / "file-001.parquet").write_bytes(b"half, no footer")
    (tmp_path / "images").mkdir()
    assert checkpoint.restore(tmp_path) == ["data/file-001.parquet"]
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file()
                  and checkpoint.CHECKPOINT not in str(p)) == ["data/file-000.parquet", "meta/info.json"]
    assert (tmp_path / "meta" / "info.json").read_text() == '{"total_episodes": 1}'
    assert not (tmp_path / "images").exists()


@pytest.mark.slow
def test_kill_9_at_five_points_loses_no_finished_episode(tmp_path: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out = tmp_path / "rec"
    assert run(out, 1).returncode == 0                      # one episode finished before any kill
    for n, point in enumerate(["data", "meta", "finalised", "checkpointed"], start=2):
        before = dict(kept(out))
        proc = run(out, n, point)
        assert proc.returncode == 137, (point, proc.stderr[-2000:])
        assert kept(out) == before, point                   # the sidecar never claims a half-written one
        assert finished_files_read(out) >= 2 * len(before), point
        again = run(out, n)                                  # resume: settle, then record what is missing
        assert again.returncode == 0, (point, again.stderr[-3000:])
        assert len(kept(out)) == n, (point, kept(out))
    kill_9_during_an_episode(out, 7)                         # kept its 6th, killed during the 7th
    assert len(kept(out)) == 6 and finished_files_read(out) >= 12
    final = run(out, 7)
    assert final.returncode == 0, final.stderr[-3000:]
    ds = LeRobotDataset(REPO, root=out, video_backend="pyav")
    assert ds.meta.total_episodes == 7 == len(kept(out))
    assert sorted(kept(out).values()) == list(range(7))
    assert len(ds) == sum(int(ds.meta.episodes[i]["length"]) for i in range(7))
    assert int(ds[len(ds) - 1]["episode_index"]) == 6
