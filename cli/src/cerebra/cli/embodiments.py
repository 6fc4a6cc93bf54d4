"""The robots the CLI runs, one registration line each (docs/CONTRACTS.md, "Adding a robot"). A
scenario picks its robot; nothing else in the CLI asks which robot it runs."""

from __future__ import annotations

from cerebra.cli.arm_embodiment import PANDA
from cerebra.cli.embodiment import CliEmbodiment
from cerebra.cli.mobile import MOBILE

EMBODIMENTS: tuple[CliEmbodiment, ...] = (MOBILE, PANDA)


def all_scenarios() -> tuple[str, ...]:
    return tuple(s for e in EMBODIMENTS for s in e.scenarios)


def for_scenario(scenario: str | None) -> CliEmbodiment:
    """The robot of `scenario`; None or a name no robot serves: the first (the mobile base, whose
    sim refuses an unknown scenario with its reason)."""
    return next((e for e in EMBODIMENTS if scenario in e.scenarios), EMBODIMENTS[0])


def for_kind(kind: str) -> CliEmbodiment | None:
    """The robot of a RobotSpec kind (None: one the CLI does not know)."""
    return next((e for e in EMBODIMENTS if e.kind == kind), None)
