"""`cerebra` entry point: each subcommand lives in its own module with `add_parser` and `run`.

Modules are imported lazily so `cerebra send` does not pay for numpy or matplotlib.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "send": ("cerebra.cli.gateway_client", "send an instruction to the robot via the gateway"),
    "stop": ("cerebra.cli.gateway_client", "stop the robot (clears the instruction)"),
    "status": ("cerebra.cli.gateway_client", "show the robot's status"),
    "up": ("cerebra.cli.up", "run sim, brain, cerebellum and gateway as local processes"),
    "eval": ("cerebra.cli.eval", "closed-loop evaluation of a brain backend"),
    "bench": ("cerebra.cli.bench", "performance benchmarks (sim, brain, cerebellum, e2e, fleet, all)"),
    "record": ("cerebra.cli.record", "record a LeRobotDataset from an expert or the running stack"),
    "curve": ("cerebra.cli.curve", "learning curve: closed-loop success of each checkpoint of a lerobot-train run"),
}


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cerebra", description="cerebra: a closed-loop embodied-AI robot stack")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        if wanted is None or name == wanted:
            p = sub.add_parser(name, help=help_text, description=help_text)
            if wanted == name:
                module = importlib.import_module(module_name)
                module.add_parser(p, name)
                p.set_defaults(_run=module.run)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def main(argv: list[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_list)
    args = parser.parse_args(args_list)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
