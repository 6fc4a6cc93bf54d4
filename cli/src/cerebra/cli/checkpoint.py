"""What makes `cerebra record` safe against SIGKILL, power loss or OOM: every kept episode is finalised
on its own (its parquet files closed, so they have their footers) before the next one starts, and the
dataset's state before each episode is written is kept beside it, so an episode interrupted while it
was being written is rolled back on resume and recorded again.

Layout: `<out>/.cerebra_checkpoint/` holds a copy of `meta/` and `files.json` (every file under
`data/` and `meta/` then); it is replaced atomically (a temporary directory renamed over it).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

CHECKPOINT = ".cerebra_checkpoint"
_TRACKED = ("data", "meta")
_SCRATCH = ("images",)   # LeRobot's temporary per-episode image files


def _files(root: Path) -> list[str]:
    out: list[str] = []
    for top in _TRACKED:
        base = root / top
        if base.is_dir():
            out += sorted(str(p.relative_to(root)) for p in base.rglob("*") if p.is_file())
    return out


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def exists(root: Path) -> bool:
    return (root / CHECKPOINT).is_dir() or (root / (CHECKPOINT + ".old")).is_dir()


def note(root: Path) -> dict[str, object]:
    """What the caller said about the checkpoint when it saved it ({} when there is none)."""
    for name in (CHECKPOINT, CHECKPOINT + ".old"):
        path = root / name / "files.json"
        if path.exists():
            return dict(json.loads(path.read_text()).get("note", {}))
    return {}


def save(root: Path, about: dict[str, object] | None = None) -> None:
    """Record the dataset's state now (call it when every file is finalised, before the next episode);
    `about` is kept with it (`note`)."""
    tmp = root / (CHECKPOINT + ".tmp")
    final = root / CHECKPOINT
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    if (root / "meta").is_dir():
        shutil.copytree(root / "meta", tmp / "meta")
    (tmp / "files.json").write_text(json.dumps({"files": _files(root), "note": about or {}}))
    old = root / (CHECKPOINT + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)
    _fsync_dir(root)


def restore(root: Path) -> list[str]:
    """Bring the dataset back to its last checkpoint: `meta/` as it was, every file written since
    removed, LeRobot's scratch images dropped. Returns the removed files (relative paths)."""
    final = root / CHECKPOINT
    if not final.is_dir():
        old = root / (CHECKPOINT + ".old")   # killed between the two renames of `save`
        if not old.is_dir():
            raise FileNotFoundError(f"{final}: no checkpoint to restore")
        os.replace(old, final)
    keep = set(json.loads((final / "files.json").read_text())["files"])
    removed = [f for f in _files(root) if f not in keep and not f.startswith("meta/")]
    for rel in removed:
        (root / rel).unlink()
    if (final / "meta").is_dir():
        tmp = root / "meta.restoring"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(final / "meta", tmp)
        shutil.rmtree(root / "meta", ignore_errors=True)
        os.replace(tmp, root / "meta")
    drop_scratch(root)
    return removed


def drop_scratch(root: Path) -> None:
    """LeRobot's temporary images of an episode that was never saved."""
    for name in _SCRATCH:
        shutil.rmtree(root / name, ignore_errors=True)
