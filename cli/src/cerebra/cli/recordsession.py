"""What every `cerebra record` run shares, whichever robot it records (record.py: the mobile base and
the dispatch; arm_record.py: the arm): the lockstep sim it starts, the recording session (seeds tried,
episodes kept and finalised one by one), and the final report."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from cerebra.cli import checkpoint
from cerebra.cli.dataset import Sidecar, resume_lerobot, stamp_info
from cerebra.cli.features import FPS, RecordError, RecordFormat
from cerebra.cli.recording import Episode


def start_sim(scenario: str | None = None) -> tuple[Any, str]:
    """A lockstep cerebra-sim on free loopback ports; an arm scenario makes it serve the arm."""
    from cerebra.cli.procs import sim_process

    svc, addr, _ = sim_process(clock="lockstep", scenario=scenario)
    log_path = os.environ.get("CEREBRA_RECORD_SIM_LOG")
    svc.log = open(log_path, "a") if log_path else None   # None: no pipe, no thread copying into /dev/null
    svc.start()
    try:
        svc.wait_ready(120)
    except (RuntimeError, TimeoutError) as err:
        svc.stop()
        raise RecordError(f"cerebra-sim did not start: {err}") from None
    return svc, addr


class Session:
    """One recording run: the dataset, its sidecar, and the seeds tried."""

    def __init__(self, args: argparse.Namespace, ds: Any, sidecar: Sidecar, fmt: RecordFormat, out: Path) -> None:
        self.args, self.ds, self.sidecar, self.fmt, self.out = args, ds, sidecar, fmt, out
        self.meta = sidecar.data
        self.kept = len(self.meta["kept"])
        self.frames_total = 0
        self.max_attempts = args.max_attempts or (2 * args.episodes + 10)

    def keep(self, seed: int, ep: Episode) -> None:
        """Write the episode and finalise it on its own (cerebra.cli.checkpoint): whatever kills the
        recorder after this returns, the episode stays loadable; killed before, it is rolled back."""
        if not checkpoint.exists(self.out):
            checkpoint.save(self.out)   # the state before the first episode this dataset gets
        index = int(self.ds.meta.total_episodes)
        self.meta["pending"], self.meta["pending_episode"] = seed, index
        self.sidecar.save()
        for fr in ep.frames:
            self.ds.add_frame(fr)
        self.ds.save_episode()
        self.ds.finalize()              # closes the parquet writers: every file has its footer
        stamp_info(self.out, self.fmt)
        checkpoint.save(self.out, {"seed": seed, "episode": index})
        self.meta["kept"][str(seed)] = self.meta.pop("pending_episode")
        self.meta["pending"] = None
        self.sidecar.save()
        self.ds = resume_lerobot(self.out, self.sidecar)   # the next episode goes into new files
        self.kept += 1
        self.frames_total += len(ep.frames)

    def record(self, next_episode: Any) -> bool:
        """Try seeds in order until enough are kept; False when interrupted (Ctrl-C, SIGTERM)."""
        from tqdm import tqdm

        args, meta = self.args, self.meta
        done = self.sidecar.done()
        bar = tqdm(total=args.episodes, initial=min(self.kept, args.episodes), unit="ep", desc="recording",
                   disable=args.no_progress, file=sys.stderr, dynamic_ncols=True)
        tried, seed = 0, args.seed
        try:
            while self.kept < args.episodes and tried < self.max_attempts:
                if seed in done:
                    seed += 1
                    continue
                tried += 1
                ep = next_episode(seed)
                if ep.frames and keeps(ep.outcome, args.label):
                    if args.label == "expert":  # how the driving policy did, for the record
                        meta.setdefault("outcomes", {})[str(seed)] = ep.outcome
                    self.keep(seed, ep)
                    bar.update(1)
                else:
                    meta["rejected"][str(seed)] = ep.outcome or "no frames"
                self.sidecar.save()
                bar.set_postfix(seed=seed, last=ep.outcome, rejected=len(meta["rejected"]))
                seed += 1
        except KeyboardInterrupt:
            return False  # the dataset is finalised by the caller; rerun the command to resume
        finally:
            bar.close()
        return True


def keeps(outcome: str, label: str) -> bool:
    """Successful episodes are kept; expert-labelled ones whenever the ground truth ended them (a
    DAgger teacher's labels of a failing policy's states are what the data is for)."""
    if outcome == "success":
        return True
    return label == "expert" and (outcome == "time limit" or outcome.startswith("collision with"))


def report(session: Session | None, wall_s: float, interrupted: bool, fps: int = FPS) -> int:
    """Print the outcome and its JSON summary -> the exit status."""
    assert session is not None
    args, meta, kept = session.args, session.meta, session.kept
    summary = {"out": str(session.out), "scenario": args.scenario, "source": args.source, "episodes": kept,
               "wanted": args.episodes, "new_frames": session.frames_total, "rejected": len(meta["rejected"]),
               "image_size": list(session.fmt.size), "fps": fps, "wall_s": round(wall_s, 1),
               "interrupted": interrupted}
    print(f"kept {kept}/{args.episodes} episodes in {session.out} ({len(meta['rejected'])} seeds rejected)")
    print(json.dumps(summary))
    if interrupted:
        print("cerebra record: interrupted; run the same command again to continue", file=sys.stderr)
        return 130
    if kept < args.episodes:
        print(f"cerebra record: only {kept} of {args.episodes} episodes after {session.max_attempts} attempts",
              file=sys.stderr)
        return 1
    return 0
