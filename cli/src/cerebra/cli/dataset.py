"""`cerebra record`'s dataset on disk: a LeRobotDataset (v3) plus the recorder's sidecar.

The sidecar (`cerebra_record.json`) lists the seeds kept or rejected, so re-running on the same
`--out` resumes. meta/info.json gets a "cerebra" key with what a policy trained on the data must
match when serving: the scan summary's sector widths and the names of observation.state
(lerobot rewrites info.json on every save, so the key is written again after each one).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from cerebra.cli import checkpoint
from cerebra.cli.features import ACTION_NAMES, FPS, FrameFormat, RecordError, RecordFormat, dataset_features

SIDE_CAR = "cerebra_record.json"
INFO = Path("meta") / "info.json"


def cerebra_info(fmt: FrameFormat) -> dict[str, Any]:
    """The "cerebra" key of meta/info.json (and the same facts in the sidecar)."""
    return fmt.info()


def stamp_info(root: Path, fmt: RecordFormat) -> None:
    """(Re)write the "cerebra" key (fmt.info()) into meta/info.json, atomically."""
    path = root / INFO
    info = json.loads(path.read_text())
    info["cerebra"] = fmt.info()
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(info, indent=4))
    os.replace(tmp, path)


class Sidecar:
    """What this recorder did in a dataset dir: which seeds were kept or rejected (for resuming)."""

    def __init__(self, path: Path, data: dict[str, Any]) -> None:
        self.path, self.data = path, data

    @classmethod
    def load(cls, root: Path) -> Sidecar | None:
        p = root / SIDE_CAR
        if not p.exists():
            return None
        try:
            return cls(p, json.loads(p.read_text()))
        except (OSError, json.JSONDecodeError) as err:
            raise RecordError(f"{p} is unreadable ({err}); remove it or choose another --out") from None

    def done(self) -> set[int]:
        return {int(s) for s in self.data["kept"]} | {int(s) for s in self.data["rejected"]}

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1, sort_keys=True))
        os.replace(tmp, self.path)


def _wanted(args: argparse.Namespace, fmt: FrameFormat) -> dict[str, Any]:
    return {"scenario": args.scenario, "source": args.source, "image_size": list(fmt.size), "state": fmt.layout,
            "scan_front_deg": fmt.front_deg, "scan_side_deg": fmt.side_deg,
            "search_first": bool(getattr(args, "search_first", False)), "label": getattr(args, "label", "driven")}


def open_dataset(out: Path, args: argparse.Namespace, fmt: FrameFormat) -> tuple[Any, Sidecar]:
    """Create a new dataset at `out`, or resume the one there; refuse anything else with a clear message."""
    size = fmt.size

    if out.exists() and not out.is_dir():
        raise RecordError(f"--out {out} exists and is not a directory")
    info = out / INFO
    sidecar = Sidecar.load(out) if out.is_dir() else None
    if sidecar is not None:
        settle_pending(out, sidecar)   # before looking for meta/: a rollback may put it back
    if info.exists():
        if sidecar is None:
            raise RecordError(f"--out {out} holds a LeRobot dataset that cerebra record did not write "
                              f"(no {SIDE_CAR}); choose another --out")
        meta = sidecar.data
        want = _wanted(args, fmt)
        # recordings from before the sector-width flags used the defaults
        defaults = {"scan_front_deg": FrameFormat(size).front_deg, "scan_side_deg": FrameFormat(size).side_deg,
                    "search_first": False, "label": "driven"}
        have = {k: meta.get(k, defaults.get(k)) for k in want}
        if have != want:
            raise RecordError(f"--out {out} was recorded with {have}, not {want}; use another --out")
        ds = resume_lerobot(out, sidecar)
        features = ds.meta.features
        expected = dataset_features(*size, fmt.layout)
        for key, spec in expected.items():
            if key not in features or tuple(features[key]["shape"]) != tuple(spec["shape"]):
                raise RecordError(f"--out {out}: feature {key} differs from what this recorder writes")
        return ds, sidecar
    if out.is_dir() and any(out.iterdir()):
        raise RecordError(f"--out {out} is a non-empty directory without a dataset (no meta/info.json); "
                          "choose a new or empty directory, or an existing cerebra recording to resume")
    repo_id = args.repo_id or f"cerebra/{args.scenario}_{args.source}"
    ds = create_lerobot(out, repo_id, FPS, dataset_features(*size, fmt.layout), "cerebra_turtlebot3_waffle")
    stamp_info(out, fmt)
    sidecar = Sidecar(out / SIDE_CAR, {"repo_id": repo_id, **_wanted(args, fmt), "fps": FPS,
                                       **cerebra_info(fmt), "action_names": ACTION_NAMES,
                                       "kept": {}, "rejected": {}, "pending": None})
    sidecar.save()
    return ds, sidecar


def settle_pending(out: Path, sidecar: Sidecar) -> None:
    """A seed left pending was being written when the recorder was stopped (killed, even): when the
    last checkpoint already holds it, it is kept; otherwise the dataset goes back to that checkpoint
    (every finished episode, each in its own finalised files) and the seed is recorded again."""
    meta = sidecar.data
    pending = meta.get("pending")
    if pending is None:
        checkpoint.drop_scratch(out)
        return
    about = checkpoint.note(out)
    if about.get("seed") == pending:
        meta["kept"][str(pending)] = about.get("episode", meta.get("pending_episode", -1))
        checkpoint.drop_scratch(out)
    elif checkpoint.exists(out):
        removed = checkpoint.restore(out)
        print(f"{out}: seed {pending} was being written when the recorder stopped: rolled back "
              f"({len(removed)} files removed); it is recorded again", file=sys.stderr)
    meta["pending"] = None
    meta.pop("pending_episode", None)
    sidecar.save()


def resume_lerobot(out: Path, sidecar: Sidecar) -> Any:
    """Open the dataset at `out` for appending; first file a seed left pending by an interruption."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    meta = sidecar.data
    settle_pending(out, sidecar)
    try:
        ds = LeRobotDataset.resume(meta["repo_id"], root=out, video_backend="pyav")
        _ = ds.meta.total_episodes
    except Exception as err:  # pyarrow.ArrowInvalid & co: a recorder killed before it finalised
        raise RecordError(f"--out {out} cannot be resumed: {type(err).__name__}: {err}. Each kept episode "
                          "is finalised before the next starts, so this dataset was damaged otherwise; "
                          "record into a new --out") from None
    if ds.meta.total_episodes != len(meta["kept"]):
        print(f"warning: {out} has {ds.meta.total_episodes} episodes but {SIDE_CAR} lists "
              f"{len(meta['kept'])} kept seeds", file=sys.stderr)
    return ds


def create_lerobot(out: Path, repo_id: str, fps: int, features: dict[str, dict[str, Any]], robot_type: str) -> Any:
    """A new, empty LeRobotDataset (v3, images stored as PNG, no videos) at `out` (absent or an empty dir)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.is_dir():
            out.rmdir()  # LeRobotDataset.create wants to make the directory itself
        if not os.access(out.parent, os.W_OK):
            raise PermissionError(f"{out.parent} is not writable")
    except OSError as err:
        raise RecordError(f"--out {out}: cannot create it ({err})") from None
    return LeRobotDataset.create(repo_id, fps=fps, features=features, root=out, robot_type=robot_type,
                                 use_videos=False, metadata_buffer_size=1, video_backend="pyav")
