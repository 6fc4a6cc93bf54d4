"""`--help` of every `cerebra` subcommand (and every part of one, such as `cerebra bench sim`) exits 0
with its help and no traceback. The tree is walked from the parser itself, so a new subcommand is covered."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from cerebra.cli.main import SUBCOMMANDS, build_parser


def _parts(parser: argparse.ArgumentParser) -> list[list[str]]:
    """Command paths below `parser`: subparsers (recursively) and the choices of a positional
    argument (how `cerebra bench` names its benchmarks)."""
    paths: list[list[str]] = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                paths.append([name])
                paths.extend([name, *rest] for rest in _parts(sub))
        elif not action.option_strings and action.choices:
            paths.extend([str(choice)] for choice in action.choices)
    return paths


def _subcommand_parser(name: str) -> argparse.ArgumentParser:
    top = build_parser([name])
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def command_paths() -> list[list[str]]:
    paths: list[list[str]] = [[]]
    for name in SUBCOMMANDS:
        paths.append([name])
        paths.extend([name, *rest] for rest in _parts(_subcommand_parser(name)))
    return paths


def test_the_walk_finds_the_bench_parts() -> None:
    paths = command_paths()
    assert ["bench", "sim"] in paths and ["bench", "fleet"] in paths and ["record"] in paths


@pytest.mark.parametrize("path", command_paths(), ids=lambda p: " ".join(p) or "cerebra")
def test_help_exits_0_without_a_traceback(path: list[str]) -> None:
    proc = subprocess.run([sys.executable, "-m", "cerebra.cli.main", *path, "--help"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr[-2000:]
    assert "usage" in proc.stdout.lower(), proc.stdout[-2000:]
