"""`cerebra eval`: closed-loop evaluation of a brain backend on the real sim, cerebellum and brain.

It starts cerebra-sim (--clock lockstep), cerebra-brain (VLA_BACKEND=<backend>) and
cerebra-cerebellum (--lockstep) as processes on free ports (or uses a running stack with
--stack), then runs each episode as docs/CONTRACTS.md says (episode.py): Stop ->
Reset(scenario, seed+i) -> SetInstruction -> watch until reached / collision / time limit -> Stop.
What is recorded and how an episode is scored: evalrun.py, evalmetrics.py; output: evalreport.py.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import IO

from cerebra.cli import evalmetrics as em
from cerebra.cli.evalbatch import Batch, batch_exit_code, batch_fields, run_episodes
from cerebra.cli.evalreport import Progress, table
from cerebra.cli.evalrun import Evaluator
from cerebra.cli.stackclient import StackError
from cerebra.common import brains
from cerebra.common.arm import ARM
from cerebra.common.procs import ProcessGroup

BACKENDS = (*brains.BACKENDS, brains.NO_BRAIN)
SCENARIOS = ("stage1", "stage2", "stage3", "stage4")
DEFAULT_INSTRUCTION = "go to the white cylinder"
# The service default asks the brain every 5 s (the cerebellum's brain_hz 0.2); a visual servo needs more.
DEFAULT_EVAL_BRAIN_HZ = 2.0


def add_parser(p: argparse.ArgumentParser, _name: str = "eval") -> None:
    p.add_argument("--backend", default=None, choices=BACKENDS,
                   help="brain backend (VLA_BACKEND); none = no brain, cerebellum fallback only "
                        f"(default: {brains.DEFAULT_BACKEND}; the arm: none)")
    p.add_argument("--scenario", default="stage2", choices=(*SCENARIOS, *ARM.scenarios),
                   help="a mobile-base arena (stage1-4) or an arm task (lift, stack, pick_place_can: armeval.py)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--instruction", default=None,
                   help=f"default: {DEFAULT_INSTRUCTION!r}; the arm: the scenario's task (cerebra record's)")
    p.add_argument("--brain-hz", type=float, default=DEFAULT_EVAL_BRAIN_HZ,
                   help=f"cerebellum brain request rate (default {DEFAULT_EVAL_BRAIN_HZ}; the service default is 0.2)")
    p.add_argument("--adversarial-mode", choices=brains.ARM_ATTACK_PATTERNS, default=None,
                   help="ADVERSARIAL_MODE for --backend adversarial (default: the brain's, charge)")
    p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                   help="extra environment for the started services (backend settings such as "
                        "LOCAL_MODEL_DIR, CLOUD_BASE_URL, CEREBELLUM_*); repeatable")
    p.add_argument("--realtime", action="store_true", help="run on the wall clock instead of lockstep")
    p.add_argument("--brain-may-fail", action="store_true",
                   help="run even when the started brain says it cannot serve (its upstream unreachable or "
                        "refusing us): the cerebellum falls back and the failures are counted")
    p.add_argument("--stack", default="",
                   help="use a running stack: sim=HOST:PORT,cerebellum=HOST:PORT[,brain=URL] "
                        "(its clock and brain are what they are)")
    p.add_argument("--json", dest="json_path", default="", metavar="FILE", help="write per-episode rows")
    p.add_argument("--plot", default="", metavar="FILE.png", help="top-down plot of every trajectory")
    p.add_argument("--log", default="", metavar="FILE", help="write the services' output here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--time-limit", type=float, default=0.0, metavar="S",
                   help="episode time limit in sim seconds (default: the scenario's, Arena.time_limit_s)")
    p.add_argument("--workers", type=int, default=1,
                   help="run the episodes on this many stacks in parallel (lockstep: the same results as one)")
    p.add_argument("--max-wall-s", type=float, default=0.0,
                   help="give up on an episode after this many wall seconds (default: 3x its time limit, min 120)")


# ---------------------------------------------------------------------------------------------
# The stack


@dataclass
class Stack:
    sim_addr: str
    cerebellum_addr: str
    brain_url: str = ""
    metrics: dict[str, str] = field(default_factory=dict)  # service -> metrics base URL
    group: ProcessGroup | None = None  # when we started it
    clock: str = "lockstep"

    def stop(self) -> None:
        if self.group is not None:
            self.group.stop()


def parse_stack(spec: str) -> Stack:
    parts = dict(item.split("=", 1) for item in spec.split(",") if "=" in item)
    unknown = set(parts) - {"sim", "cerebellum", "brain"}
    if unknown or "sim" not in parts or "cerebellum" not in parts:
        raise SystemExit(f"--stack wants sim=HOST:PORT,cerebellum=HOST:PORT[,brain=URL]; got {spec!r}")
    return Stack(parts["sim"], parts["cerebellum"], parts.get("brain", ""), clock="external")


def parse_env(items: Iterable[str]) -> dict[str, str]:
    env: dict[str, str] = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--env wants KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        env[k] = v
    return env


def start_stack(backend: str, realtime: bool, brain_hz: float, env: dict[str, str], log: IO[str] | None = None,
                scenario: str = "stage1", brain_may_fail: bool = False) -> Stack:
    """Start sim, brain (unless backend none) and cerebellum as processes on free ports. The sim and the
    brain start side by side; the cerebellum once the sim serves (it asks the sim what it drives)."""
    from cerebra.cli.procs import brain_process, cerebellum_process, sim_process

    group = ProcessGroup(log=log)
    clock = "realtime" if realtime else "lockstep"
    try:
        sim, sim_addr, sim_metrics = sim_process(clock=clock, scenario=scenario, env=env)
        group.launch(sim)
        metrics = {"sim": sim_metrics}
        brain_url, brain = "", None
        if backend != "none":
            brain, brain_url = brain_process(backend, env=env, accept_unready=brain_may_fail)
            metrics["brain"] = brain_url
            group.launch(brain)
        group.wait(sim, wait_s=120)
        cerebellum, cb_addr, metrics["cerebellum"] = cerebellum_process(
            sim_addr=sim_addr, brain_url=brain_url, brain_hz=brain_hz, lockstep=not realtime, env=env)
        group.launch(cerebellum)
        if brain is not None:
            group.wait(brain, wait_s=300)
        group.wait(cerebellum, wait_s=60)
    except BaseException:
        group.stop()
        raise
    return Stack(sim_addr, cb_addr, brain_url, metrics, group, clock)


def workers_error(args: argparse.Namespace) -> str | None:
    """Why --workers cannot be used as given, or None (the mobile base's eval and the arm's)."""
    if args.workers < 1 or (args.stack and args.workers > 1):
        return "--workers must be at least 1 (and 1 with --stack)"
    return None


def add_stacks(args: argparse.Namespace, env: dict[str, str], log: IO[str] | None, stacks: list[Stack]) -> None:
    """Append the running stack (--stack) or --workers stacks started here to `stacks`, one by one, so
    the caller's cleanup stops those already started when a later one fails."""
    if args.stack:
        stacks.append(parse_stack(args.stack))
    while len(stacks) < args.workers:
        stacks.append(start_stack(args.backend, args.realtime, args.brain_hz, env, log=log, scenario=args.scenario,
                                  brain_may_fail=getattr(args, "brain_may_fail", False)))


def run(args: argparse.Namespace) -> int:
    if args.scenario in ARM.scenarios:
        from cerebra.cli import armeval

        return armeval.run(args)
    if args.backend is None:
        args.backend = brains.DEFAULT_BACKEND
    if args.instruction is None:
        args.instruction = DEFAULT_INSTRUCTION
    try:
        return _run(args)
    except StackError as err:
        print(f"cerebra eval: error: {err}", file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise SystemExit("--episodes must be at least 1")
    if (err := workers_error(args)) is not None:
        print(f"cerebra eval: error: {err}", file=sys.stderr)
        return 2
    env = parse_env(args.env)
    if args.adversarial_mode:
        env["ADVERSARIAL_MODE"] = args.adversarial_mode
    log = open(args.log, "w") if args.log else None
    wall0 = time.monotonic()
    stacks: list[Stack] = []
    evs: list[Evaluator] = []
    batch = Batch()
    try:
        if not args.stack and not args.quiet:
            print(f"starting {args.workers} x sim, {'brain, ' if args.backend != 'none' else ''}cerebellum "
                  f"({'realtime' if args.realtime else 'lockstep'}) ...", file=sys.stderr)
        add_stacks(args, env, log, stacks)
        evs = [Evaluator(s.sim_addr, s.cerebellum_addr, s.clock, args.instruction, args.max_wall_s,
                         args.time_limit) for s in stacks]
        progress = Progress(args.episodes, not args.quiet)
        runs = run_episodes(evs, args.scenario, [args.seed + i for i in range(args.episodes)],
                            lambda r, rs: progress.update(r, sum(x.result.success for x in rs),
                                                          sum(x.result.collisions for x in rs)), batch)
    finally:
        for ev in evs:
            ev.close()
        for s in reversed(stacks):
            s.stop()
        if log:
            log.close()
    stack = stacks[0]
    results = [r.result for r in runs]
    summary = em.summarize(results)
    out = {
        **summary,
        "backend": args.backend, "scenario": args.scenario, "seed": args.seed,
        "clock": "realtime" if args.realtime else ("lockstep" if stack.clock != "external" else "external"),
        "brain_hz": args.brain_hz if not args.stack else None,
        "instruction": args.instruction,
        "time_limit_s": args.time_limit or None,
        "wall_s": round(time.monotonic() - wall0, 2),
    }
    if args.adversarial_mode or args.backend == "adversarial":
        out["adversarial_mode"] = args.adversarial_mode or env.get("ADVERSARIAL_MODE", "charge")
    gaps = sum(r.obs_gaps for r in runs)
    if gaps:
        out["observations_missed"] = gaps
        print(f"warning: the eval missed {gaps} observations; metrics may be less exact", file=sys.stderr)
    missed = sum(r.ticks_missed for r in runs)
    if missed:
        # Not part of the deterministic figures: it depends on scheduling, like wall_s.
        out["status_ticks_missed"] = missed
        print(f"warning: {missed} cerebellum status ticks were not seen (a watcher 256 ticks behind loses the "
              "oldest); decision shares count the ticks seen", file=sys.stderr)
    out.update(batch_fields(batch))
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump({"summary": out, "episodes": [r.row() for r in results]}, f, indent=1)
    if args.plot and runs:
        from cerebra.cli.evalplot import plot_episodes

        plot_episodes([(r.arena, r.result) for r in runs], args.plot, debugs=[r.brain_debug for r in runs],
                      title=f"{args.backend} on {args.scenario}: success {100 * summary['success_rate']:.0f}%, "
                            f"SPL {summary['spl']:.2f}, collisions {summary['collisions']}")
    if results:
        print(table(results, summary))
    print(json.dumps(out))
    return batch_exit_code(batch)
