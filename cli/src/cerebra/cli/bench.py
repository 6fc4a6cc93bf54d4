"""`cerebra bench [sim|brain|cerebellum|e2e|fleet|all]`.

Each benchmark is a module run in its own Python process (`python -m MODULE`), so
service code stays in its own package and one benchmark's threads never disturb
another's. Each prints progress and, as its last stdout line, one JSON object.
`all` runs sim, brain, cerebellum and e2e and prints every figure in one JSON object.
`cerebra bench NAME --help` shows that benchmark's own options.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from typing import Any

BENCHES: dict[str, str] = {
    "sim": "cerebra.sim.bench",
    "brain": "cerebra.brain.bench",
    "cerebellum": "cerebra.cerebellum.bench",
    "e2e": "cerebra.cli.bench_e2e",
    "fleet": "cerebra.cli.bench_fleet",
}
ALL = ["sim", "brain", "cerebellum", "e2e"]


def add_parser(p: argparse.ArgumentParser, _name: str) -> None:
    p.add_argument("which", nargs="?", default="all", choices=[*BENCHES, "all"])
    p.add_argument("extra", nargs=argparse.REMAINDER, help="options passed to the benchmark module")


HELP = {"-h", "--help"}


def run_one(name: str, extra: list[str]) -> dict[str, Any]:
    """Run one benchmark module; its stderr and non-final stdout lines pass through."""
    proc = subprocess.run([sys.executable, "-m", BENCHES[name], *extra], stdout=subprocess.PIPE, text=True)
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    for line in lines[:-1]:
        print(line)
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"benchmark {name} failed (exit {proc.returncode})")
    try:
        figures = json.loads(lines[-1])
    except ValueError:
        figures = None
    if not isinstance(figures, dict):
        raise SystemExit(f"benchmark {name} did not end with a JSON object; its last line: {lines[-1][:200]!r}")
    return figures


def show_help(name: str, extra: list[str]) -> int:
    """`cerebra bench NAME --help`: the benchmark module's own help, straight through."""
    return subprocess.run([sys.executable, "-m", BENCHES[name], *extra]).returncode


def run(args: argparse.Namespace) -> int:
    if HELP & set(args.extra):
        if args.which == "all":
            print(f"usage: cerebra bench all\n\nruns {', '.join(ALL)} with their defaults (no options); "
                  "see cerebra bench NAME --help for each one's options")
            return 0
        return show_help(args.which, args.extra)
    names = ALL if args.which == "all" else [args.which]
    figures: dict[str, Any] = {}
    for name in names:
        result = run_one(name, args.extra if args.which != "all" else [])
        if args.which == "all":
            print(f"{name}: {json.dumps(result)}")
        figures.update(result)
    print(json.dumps(figures))
    return 0
