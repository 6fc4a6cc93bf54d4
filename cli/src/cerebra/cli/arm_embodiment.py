"""The robosuite Panda arm as the CLI's embodiment: its eval (armeval.py), its recorder (arm_record.py)
and the brains that can drive it (lerobot or adversarial, told by ARM_BRAIN_ENV that they serve the arm)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cerebra.cli.embodiment import CliEmbodiment
from cerebra.common import brains
from cerebra.common.arm import ARM

# What the brain needs in its environment to serve the arm's /act shape.
ARM_BRAIN_ENV: dict[str, str] = {"LEROBOT_ROBOT": ARM.kind, "ADVERSARIAL_ROBOT": ARM.kind}


def _eval(args: argparse.Namespace) -> int:
    from cerebra.cli import armeval

    return armeval.run(args, ARM_BRAIN_ENV)


def _record(args: argparse.Namespace, out: Path) -> int:
    from cerebra.cli.arm_record import run_arm

    return run_arm(args, out)


PANDA = CliEmbodiment(kind=ARM.kind, label="the arm", scenarios=ARM.scenarios,
                      backends=brains.ARM_BACKENDS, default_backend=brains.ARM_DEFAULT_BACKEND,
                      task="lift the cube", brain_env=ARM_BRAIN_ENV, eval=_eval, record=_record)
