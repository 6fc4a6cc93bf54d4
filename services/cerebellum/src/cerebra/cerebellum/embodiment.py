"""What a robot supplies to the cerebellum (one `CerebellumEmbodiment` per robot, registered in
embodiments.py): its RobotSpec kind and its control loop, built from the settings and the sim's spec.
A loop brings the robot's parts to LoopBase: its sim decoder (a SimLink subclass), its brain request
builder and answer parser, its safety chain and its status fields; the tick accounting is LoopBase's."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .loopbase import LoopBase
    from .metrics import Metrics
    from .robotspec import RobotSpec
    from .settings import CerebellumSettings

type LoopFactory = Callable[[CerebellumSettings, RobotSpec, Metrics, Callable[[], None] | None], LoopBase[Any, Any]]


@dataclass(frozen=True)
class CerebellumEmbodiment:
    kind: str                 # RobotSpec.kind
    build_loop: LoopFactory   # ValueError (a start-up error) when the spec or scene cannot be driven safely
