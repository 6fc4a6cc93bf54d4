"""`cerebra record`: record a LeRobotDataset (v3) of closed-loop driving in the sim.

Two sources (recording.py):
- `expert` (default): starts its own lockstep `cerebra-sim` (or uses `--sim-addr`) and drives
  with the privileged expert (A* on ground truth, cerebellum limits);
- `stack`: records what a running stack does (any brain): for each seed it resets the sim,
  sets the instruction on the cerebellum and pairs every observation with the twist the
  cerebellum sent for it (from its status stream), until reached / collision / time limit.
  A stack that fails under the recording (a stream drops) ends it with an error: that seed
  is not filed as rejected. With `--label expert` the stack's brain drives but each frame's
  action is the expert's command for that state (DAgger relabelling), and every episode the
  ground truth ended (reached, collision, time limit) is kept.

An arm scenario (lift, stack, pick_place_can) records the arm instead: its scripted expert in a
lockstep arm sim (arm_record.py).

Otherwise only successful, collision-free episodes are kept. Re-running on the same `--out` resumes:
seeds already recorded or rejected there are skipped (see `cerebra_record.json`, dataset.py).
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from pathlib import Path
from typing import Any

from cerebra.cli.dataset import SIDE_CAR, open_dataset, stamp_info
from cerebra.cli.embodiments import for_scenario
from cerebra.cli.features import STATE_LAYOUTS, FrameFormat, RecordError
from cerebra.cli.recording import Episode, StackRecorder, run_expert_episode
from cerebra.cli.recordsession import Session, report, start_sim
from cerebra.cli.stackclient import StackClient, StackError
from cerebra.common import scan as scan_summary

__all__ = ["SIDE_CAR", "add_parser", "run"]


# ---------------------------------------------------------------- CLI


def _parse_size(text: str) -> tuple[int, int] | None:
    if text in ("", "0", "native"):
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 96x72, got {text!r}") from None
    if not (8 <= w <= 4096 and 8 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"image size {text} out of range")
    return w, h


def _half_width(text: str) -> float:
    try:
        deg = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected degrees, got {text!r}") from None
    if not 0.0 < deg <= 90.0:
        raise argparse.ArgumentTypeError(f"a sector half-width must be in (0, 90] degrees, got {deg:g}")
    return deg


def add_parser(p: argparse.ArgumentParser, name: str) -> None:
    p.add_argument("--scenario", default="stage2",
                   help="stage1..stage4 (mobile base) or lift, stack, pick_place_can (arm) (default stage2)")
    p.add_argument("--episodes", type=int, default=20, help="successful episodes to keep (default 20)")
    p.add_argument("--seed", type=int, default=0, help="first seed; seeds are tried in order (default 0)")
    p.add_argument("--out", required=True, type=Path, help="dataset directory (new, empty, or one to resume)")
    p.add_argument("--source", choices=["expert", "stack"], default="expert",
                   help="expert: privileged planner in a lockstep sim; stack: record the running stack")
    p.add_argument("--image-size", type=_parse_size, default=None, metavar="WxH",
                   help="store frames at this size, e.g. 96x72 for CPU training (default: the sim's)")
    p.add_argument("--state", choices=sorted(STATE_LAYOUTS), default="odom_scan",
                   help="observation.state layout: odom_scan = [v, omega, front, left, right, global minima] "
                        "(default), scan = the four minima only")
    p.add_argument("--repo-id", default="", help="dataset repo id stored in the metadata (default cerebra/<scenario>_<source>)")
    p.add_argument("--max-attempts", type=int, default=0,
                   help="give up after this many seeds were tried (default 2*episodes+10)")
    p.add_argument("--tail-frames", type=int, default=5,
                   help="expert: frames kept at rest after reaching, so a policy learns to stay stopped (default 5)")
    p.add_argument("--search-first", action="store_true",
                   help="expert: turn on the spot (counter-clockwise) until the camera sees the target, then drive; "
                        "demonstrations a camera-only policy can imitate (it cannot know where an unseen target is)")
    p.add_argument("--label", choices=["driven", "expert"], default="driven",
                   help="stack: the action recorded for each observation: driven = the twist the cerebellum sent "
                        "(default), expert = the expert's command for that state (DAgger: a policy drives, the "
                        "expert labels; failed episodes are kept too). --search-first applies to the labels")
    p.add_argument("--sim-addr", default="",
                   help="use this sim (expert: must run --clock lockstep); default: start one (expert) "
                        "or 127.0.0.1:50051 (stack)")
    p.add_argument("--cerebellum-addr", default="127.0.0.1:50052", help="stack: the running cerebellum")
    p.add_argument("--episode-timeout-s", type=float, default=600.0, help="stack: wall-clock limit per episode")
    p.add_argument("--scan-front-deg", type=_half_width, default=scan_summary.FRONT_DEG, metavar="DEG",
                   help="observation.state front sector: +-DEG around straight ahead; match the cerebellum's "
                        f"setting (default {scan_summary.FRONT_DEG:g})")
    p.add_argument("--scan-side-deg", type=_half_width, default=scan_summary.SIDE_DEG, metavar="DEG",
                   help="observation.state side sectors: +-DEG around +-90 deg; match the cerebellum's "
                        f"setting (default {scan_summary.SIDE_DEG:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except RecordError as err:
        print(f"cerebra record: error: {err}", file=sys.stderr)
        return 2
    except StackError as err:
        print(f"cerebra record: error: {err}; the seed in progress was not filed, run the same command "
              "again to resume", file=sys.stderr)
        return 1


def _check_out(out: Path) -> None:
    """Refuse a bad --out before paying for the heavy imports and the sim."""
    if out.exists() and not out.is_dir():
        raise RecordError(f"--out {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / "meta" / "info.json").exists():
        raise RecordError(f"--out {out} is a non-empty directory without a dataset (no meta/info.json); "
                          "choose a new or empty directory, or an existing cerebra recording to resume")


def _connect(client: StackClient, args: argparse.Namespace) -> tuple[StackRecorder | None, Any]:
    """Check the stack answers and start watching it -> (stack recorder or None for the expert, first
    observation, which tells the native frame size). A stack that fails here is a RecordError (exit 2)."""
    try:
        client.ensure_reachable()
        stack = StackRecorder(client, args.label, args.search_first) if args.source == "stack" else None
        if stack is None:
            client.watch_observations(omit_image=False)
        _, first = client.reset_sim(args.scenario, args.seed)
    except StackError as err:
        raise RecordError(str(err)) from None
    return stack, first


def _run(args: argparse.Namespace) -> int:
    if args.episodes <= 0:
        raise RecordError("--episodes must be > 0")
    if args.label == "expert" and args.source != "stack":
        raise RecordError("--label expert relabels what a running stack does: it needs --source stack "
                          "(the expert source records the expert's own commands already)")
    out: Path = args.out.expanduser().resolve()
    _check_out(out)
    _quiet_libraries()
    _sigterm_interrupts()
    own = for_scenario(args.scenario).record   # another robot's recorder (the arm's: arm_record.py)
    if own is not None:
        return own(args, out)
    sim_proc = None
    addr = args.sim_addr or ("127.0.0.1:50051" if args.source == "stack" else "")
    if not addr:
        sim_proc, addr = start_sim()
    client = StackClient(addr, args.cerebellum_addr if args.source == "stack" else "")
    session = None
    t0 = time.monotonic()
    try:
        stack, first = _connect(client, args)
        size = args.image_size or (first.frame.width, first.frame.height)
        fmt = FrameFormat(size, args.state, args.scan_front_deg, args.scan_side_deg)
        ds, sidecar = open_dataset(out, args, fmt)
        session = Session(args, ds, sidecar, fmt, out)
        t0 = time.monotonic()

        def next_episode(seed: int) -> Episode:
            if stack is not None:
                return stack.run_episode(args.scenario, seed, fmt, args.episode_timeout_s)
            return run_expert_episode(client, args.scenario, seed, fmt, args.tail_frames, args.search_first)

        interrupted = not session.record(next_episode)
    finally:
        if session is not None:
            session.ds.finalize()
            stamp_info(out, session.fmt)
        client.close()
        if sim_proc is not None:
            sim_proc.stop()
    assert session is not None
    return report(session, time.monotonic() - t0, interrupted)


def _sigterm_interrupts() -> None:
    """SIGTERM (docker stop, kill) ends a recording like Ctrl-C: the dataset is finalised and resumable."""
    import signal

    def _raise(_sig: int, _frame: object) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise)


def _not_our_info_key(record: logging.LogRecord) -> bool:
    """lerobot warns about every info.json key it does not know; "cerebra" is ours on purpose."""
    return "Unknown fields in DatasetInfo: ['cerebra']" not in record.getMessage()


def _quiet_libraries() -> None:
    """Keep our progress bar the only one: Hugging Face datasets prints a bar per saved episode."""

    try:
        import datasets

        datasets.disable_progress_bars()
    except ImportError:
        pass
    logging.getLogger("lerobot").setLevel(logging.WARNING)
    logging.getLogger("lerobot.datasets.utils").addFilter(_not_our_info_key)
