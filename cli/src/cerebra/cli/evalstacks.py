"""The stacks a `cerebra eval` runs its episodes on, whichever robot (eval.py: the mobile base and the
dispatch; armeval.py: the arm): sim, brain and cerebellum started as processes on free ports, or a
running stack named by --stack."""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import IO

from cerebra.common.procs import ProcessGroup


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
