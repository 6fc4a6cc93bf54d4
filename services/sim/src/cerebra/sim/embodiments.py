"""The robots cerebra-sim serves, one registration line each (docs/CONTRACTS.md, "Adding a robot").
The first scenario picks the robot; nothing else in the sim asks which robot it is."""

from __future__ import annotations

from cerebra.sim.arm.embodiment import PANDA
from cerebra.sim.embodiment import SimEmbodiment
from cerebra.sim.mobile import MOBILE

EMBODIMENTS: tuple[SimEmbodiment, ...] = (MOBILE, PANDA)


def all_scenarios() -> tuple[str, ...]:
    return tuple(s for e in EMBODIMENTS for s in e.scenarios)


def for_scenario(scenario: str) -> SimEmbodiment:
    """The robot that serves `scenario`; KeyError naming every known scenario."""
    for e in EMBODIMENTS:
        if scenario in e.scenarios:
            return e
    raise KeyError(f"unknown scenario {scenario!r}; expected one of {', '.join(all_scenarios())}")
