"""`cerebra eval --scenario lift|stack|pick_place_can`: closed-loop evaluation on the arm stack.

It starts cerebra-sim (--scenario <task>, lockstep unless --realtime), cerebra-brain (VLA_BACKEND=
<backend>, its robot-specific backends pointed at the arm) and cerebra-cerebellum, or uses a running
stack (--stack), --workers of them sharing out the seeds; mobile-only backends and flags are refused (exit 2). Per episode (episode.py): Stop -> Reset(scenario, seed + i) -> SetInstruction (the
scenario's task, `cerebra record`'s) -> until the task's first success or the time limit -> Stop.
Scores: armmetrics.py; recording and the end of an episode: armwatch.py; table: armreport.py.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping
from typing import Any

from cerebra.cli import armmetrics as am
from cerebra.cli.arm_record import ARM_TASKS
from cerebra.cli.armreport import progress_line, table
from cerebra.cli.armwatch import ArmEvaluator, ArmRun
from cerebra.cli.evalbatch import Batch, batch_exit_code, batch_fields
from cerebra.cli.evalstacks import add_stacks, parse_env, workers_error
from cerebra.cli.stackclient import StackError
from cerebra.common import brains
from cerebra.common.arm import ARM

# Flags of `cerebra eval` the arm eval does not take: flag -> (its value when not given, what it does).
MOBILE_ONLY: dict[str, tuple[object, str]] = {
    "plot": ("", "--plot (a top-down map of the base's trajectories)"),
}


def usage_error(args: argparse.Namespace) -> str | None:
    """Why these arguments do not make an arm eval, or None."""
    if args.scenario not in ARM.scenarios:
        return f"unknown arm scenario {args.scenario!r}; expected one of {', '.join(ARM.scenarios)}"
    for flag, (unset, what) in MOBILE_ONLY.items():
        if getattr(args, flag, unset) != unset:
            return f"{what} is for the mobile base only, not with the arm scenario {args.scenario!r}"
    if args.backend is not None and args.backend not in brains.ARM_BACKENDS:
        return (f"--backend {args.backend!r} drives only the mobile base, and scenario {args.scenario!r} is the arm; "
                f"use --backend {', '.join(brains.ARM_BACKENDS[:-1])} or {brains.ARM_BACKENDS[-1]} (the cerebellum alone)")
    if args.episodes < 1:
        return "--episodes must be at least 1"
    if (err := workers_error(args)) is not None:
        return err
    if args.time_limit < 0:
        return "--time-limit must not be negative"
    return None


def run(args: argparse.Namespace, brain_env: Mapping[str, str]) -> int:
    """The arm's eval; `brain_env`: what its brain needs to serve the arm (arm_embodiment.ARM_BRAIN_ENV)."""
    err = usage_error(args)
    if err is not None:
        print(f"cerebra eval: error: {err}", file=sys.stderr)
        return 2
    if args.backend is None:
        args.backend = brains.ARM_DEFAULT_BACKEND
    try:
        return _run(args, brain_env)
    except StackError as e:
        print(f"cerebra eval: error: {e}", file=sys.stderr)
        return 1


def _episodes(args: argparse.Namespace, stacks: list[Any], instruction: str,
              batch: Batch) -> list[am.ArmEpisodeResult]:
    """One episode per seed, spread over the stacks (lockstep: the same results as on one); what did not
    finish is in `batch`."""
    from cerebra.cli.evalbatch import run_episodes

    def progress(run: ArmRun, runs: list[ArmRun]) -> None:
        if not args.quiet:
            print(progress_line(len(runs), args.episodes, sum(r.result.success for r in runs), run.result),
                  file=sys.stderr, flush=True)

    evs: list[ArmEvaluator] = []
    try:
        for st in stacks:
            evs.append(ArmEvaluator(st.sim_addr, st.cerebellum_addr, st.clock, instruction, args.max_wall_s,
                                    args.time_limit))
        runs = run_episodes(evs, args.scenario, [args.seed + i for i in range(args.episodes)], progress, batch)
    finally:
        for ev in evs:
            ev.close()
    return [r.result for r in runs]


def _run(args: argparse.Namespace, brain_env: Mapping[str, str]) -> int:
    env = {**brain_env, **parse_env(args.env)}
    if args.adversarial_mode:
        env["ADVERSARIAL_MODE"] = args.adversarial_mode
    instruction = args.instruction or ARM_TASKS[args.scenario]
    wall0 = time.monotonic()
    log = open(args.log, "w") if args.log else None
    try:
        if not args.stack and not args.quiet:
            print(f"starting {args.workers} x the arm sim ({args.scenario}), "
                  f"{'brain, ' if args.backend != 'none' else ''}cerebellum "
                  f"({'realtime' if args.realtime else 'lockstep'}) ...", file=sys.stderr)
        stacks: list[Any] = []
        batch = Batch()
        try:
            add_stacks(args, env, log, stacks)
            results = _episodes(args, stacks, instruction, batch)
        finally:
            for st in reversed(stacks):
                st.stop()
    finally:
        if log:
            log.close()
    summary = am.summarize(results)
    out: dict[str, Any] = {
        **summary, "backend": args.backend, "scenario": args.scenario, "seed": args.seed,
        "clock": "external" if args.stack else ("realtime" if args.realtime else "lockstep"),
        "brain_hz": args.brain_hz if not args.stack else None, "instruction": instruction,
        "time_limit_s": args.time_limit or None, "workers": len(stacks),
        "wall_s": round(time.monotonic() - wall0, 2),
    }
    if args.adversarial_mode or args.backend == "adversarial":
        out["adversarial_mode"] = args.adversarial_mode or env.get("ADVERSARIAL_MODE", "charge")
    out.update(batch_fields(batch))
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump({"summary": out, "episodes": [r.row() for r in results]}, f, indent=1)
    if results:
        print(table(results, summary))
    print(json.dumps(out))
    return batch_exit_code(batch)
