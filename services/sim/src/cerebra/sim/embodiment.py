"""What a simulated robot supplies to cerebra-sim (one `SimEmbodiment` per robot, registered in
embodiments.py): its kind, the scenarios that pick it, and how to build its engine. Import-light:
an entry imports its physics only when `build` is called (MuJoCo wants MUJOCO_GL set first)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cerebra.sim.engineapi import Engine
    from cerebra.sim.settings import SimSettings


@dataclass(frozen=True)
class SimEmbodiment:
    kind: str                                           # RobotSpec.kind
    scenarios: tuple[str, ...]                          # the scenarios this robot is served for
    build: Callable[[SimSettings], Engine]              # the engine for the settings' first scenario
    # `cerebra bench sim --scenario ...` of this robot -> its JSON figures (None: the mobile base's, bench.py)
    bench: Callable[[argparse.Namespace], dict[str, Any]] | None = None
