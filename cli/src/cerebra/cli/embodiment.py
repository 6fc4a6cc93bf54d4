"""What a robot supplies to the CLI (one `CliEmbodiment` per robot, registered in embodiments.py): the
scenarios that pick it, the brains that can drive it, its default task, and its own eval and record
(None: eval.py's and record.py's, the mobile base's). Import-light: an entry imports its eval or
recorder only when called."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class CliEmbodiment:
    kind: str                          # RobotSpec.kind
    label: str                         # for help texts
    scenarios: tuple[str, ...]
    backends: tuple[str, ...]          # brain backends that can drive it
    default_backend: str               # `cerebra up`'s without --backend / VLA_BACKEND
    task: str                          # the default instruction
    brain_env: Mapping[str, str] = field(default_factory=dict)   # what its brain needs to serve its /act shape
    eval: Callable[[argparse.Namespace], int] | None = None
    record: Callable[[argparse.Namespace, Path], int] | None = None
