"""`cerebra curve`: a learning curve — closed-loop success of every checkpoint of one `lerobot-train` run.

Each checkpoint (`RUN/checkpoints/<step>/pretrained_model`) is served as the `lerobot` brain and scored
by `cerebra eval` on the same seeds, one after the other; the curve is success (and SPL, for the
mobile base) against training steps, written as JSON and, with `--plot`, as a PNG. `best_step` names the
checkpoint to keep (highest success, then SPL, then the earlier step): score it on validation seeds, never
on the seeds it is then tested on. `--resume` adds only the checkpoints the `--json` file lacks, so a
curve can follow a run that is still training.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from cerebra.common.procs import console_script


@dataclass(frozen=True)
class CurvePoint:
    step: int
    checkpoint: str
    success_rate: float
    spl: float | None
    episodes: int


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """The run's numbered checkpoints that hold a policy, by step ("last" is a link to one of them)."""
    root = run_dir / "checkpoints"
    if not root.is_dir():
        raise FileNotFoundError(f"{run_dir}: no checkpoints/ folder (is it a lerobot-train --output_dir?)")
    found = []
    for child in root.iterdir():
        model = child / "pretrained_model"
        if child.name.isdigit() and (model / "config.json").is_file():
            found.append((int(child.name), model))
    return sorted(found)


def eval_command(model: Path, args: argparse.Namespace) -> list[str]:
    cmd = [console_script("cerebra"), "eval", "--backend", "lerobot", "--scenario", args.scenario,
           "--episodes", str(args.episodes), "--seed", str(args.seed), "--quiet",
           "--env", f"LEROBOT_POLICY_PATH={model}"]
    return cmd + list(args.eval_arg)


def run_eval(cmd: list[str]) -> dict[str, Any]:
    """Run one `cerebra eval` and return its JSON summary (its last stdout line)."""
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"`{' '.join(cmd)}` exited {proc.returncode} without a JSON summary")
    summary: dict[str, Any] = json.loads(lines[-1])
    return summary


def point(step: int, model: Path, summary: dict[str, Any]) -> CurvePoint:
    spl = summary.get("spl")
    return CurvePoint(step, str(model), float(summary["success_rate"]), None if spl is None else float(spl),
                      int(summary["episodes"]))


def learning_curve(models: list[tuple[int, Path]], args: argparse.Namespace,
                   evaluate: Callable[[list[str]], dict[str, Any]] | None = None) -> list[CurvePoint]:
    evaluate = evaluate or run_eval
    points = []
    for step, model in models:
        p = point(step, model, evaluate(eval_command(model, args)))
        print(f"step {step:>7}: success {p.success_rate:.2f}" + ("" if p.spl is None else f", SPL {p.spl:.3f}"),
              file=sys.stderr, flush=True)
        points.append(p)
    return points


def best(points: list[CurvePoint]) -> CurvePoint:
    """The checkpoint to keep: highest success, then highest SPL, then the earliest step."""
    return max(points, key=lambda p: (p.success_rate, p.spl if p.spl is not None else 0.0, -p.step))


CURVE_KEYS = ("run", "scenario", "episodes", "seed", "eval_args")


def previous_points(path: Path, want: dict[str, Any]) -> list[CurvePoint]:
    """The points of an earlier curve in `path` (none if it does not exist); ValueError when it was
    made with other settings, which would mix two curves in one."""
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    have = {k: data.get(k, [] if k == "eval_args" else None) for k in CURVE_KEYS}
    diff = {k: have[k] for k in CURVE_KEYS if have[k] != want[k]}
    if diff:
        raise ValueError(f"{path} holds a curve made with {diff}, not {({k: want[k] for k in diff})}")
    return [CurvePoint(**p) for p in data["points"]]


def plot(points: list[CurvePoint], path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.5), dpi=120)
    steps = [p.step for p in points]
    ax.plot(steps, [p.success_rate for p in points], "o-", label="success rate")
    spls = [p.spl for p in points if p.spl is not None]
    if len(spls) == len(points):
        ax.plot(steps, spls, "s--", label="SPL")
    ax.set_xlabel("training steps")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def add_parser(p: argparse.ArgumentParser, _name: str = "curve") -> None:
    p.add_argument("run", help="a lerobot-train --output_dir (with checkpoints/<step>/pretrained_model)")
    p.add_argument("--scenario", default="stage1")
    p.add_argument("--episodes", type=int, default=20, help="episodes per checkpoint (default 20)")
    p.add_argument("--seed", type=int, default=0, help="first seed, the same for every checkpoint")
    p.add_argument("--steps", default="", metavar="N,N,...", help="only these checkpoints (default: all)")
    p.add_argument("--json", dest="json_path", default="", metavar="FILE", help="write the curve here")
    p.add_argument("--plot", default="", metavar="FILE.png", help="plot success (and SPL) against steps")
    p.add_argument("--resume", action="store_true",
                   help="keep the points already in --json FILE and evaluate only the other checkpoints")
    p.add_argument("--eval-arg", action="append", default=[], metavar="ARG",
                   help="one more argument for each `cerebra eval` (repeat), e.g. --eval-arg=--time-limit=30")


def run(args: argparse.Namespace) -> int:
    try:
        models = checkpoints(Path(args.run))
    except FileNotFoundError as e:
        print(f"cerebra curve: {e}", file=sys.stderr)
        return 2
    if args.steps:
        try:
            wanted = {int(s) for s in args.steps.split(",") if s.strip()}
        except ValueError:
            print(f"cerebra curve: --steps {args.steps!r} is not a list of integers", file=sys.stderr)
            return 2
        models = [(s, m) for s, m in models if s in wanted]
    want = {"run": args.run, "scenario": args.scenario, "episodes": args.episodes, "seed": args.seed,
            "eval_args": list(args.eval_arg)}
    previous: list[CurvePoint] = []
    if args.resume:
        if not args.json_path:
            print("cerebra curve: --resume needs --json FILE (the curve to add to)", file=sys.stderr)
            return 2
        try:
            previous = previous_points(Path(args.json_path), want)
        except (ValueError, KeyError, TypeError) as e:
            print(f"cerebra curve: cannot resume: {e}", file=sys.stderr)
            return 2
        done = {p.step for p in previous}
        models = [(s, m) for s, m in models if s not in done]
    if not models and not previous:
        print(f"cerebra curve: no checkpoints to evaluate in {args.run}", file=sys.stderr)
        return 2
    try:
        points = sorted(previous + learning_curve(models, args), key=lambda p: p.step)
    except RuntimeError as e:
        print(f"cerebra curve: {e}", file=sys.stderr)
        return 1
    out = {**want, "points": [asdict(p) for p in points], "best_step": best(points).step}
    if args.json_path:
        Path(args.json_path).write_text(json.dumps(out, indent=1) + "\n")
    if args.plot:
        plot(points, args.plot, f"{Path(args.run).name}: {args.scenario}, {args.episodes} episodes from seed {args.seed}")
    print(json.dumps(out))
    return 0
