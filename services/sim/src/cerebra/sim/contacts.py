"""Collision onsets of the robot with the arena, with the physics state at the step they begin.

For eval blame (docs/CONTRACTS.md, "Collisions"): who moved into whom is read from the velocities and
the contact normal of the physics step in which the contact begins, so it is deterministic in lockstep.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import mujoco


@dataclass(frozen=True)
class Contact:
    """One collision onset. Velocities in m/s and the normal are world-frame x/y."""

    sim_time: float
    name: str                          # geom name of what the robot touched
    robot_v: tuple[float, float]       # the robot's velocity entering the step (before the contact impulse)
    other_v: tuple[float, float]       # the other body's velocity then (0 for walls and fixed obstacles)
    normal: tuple[float, float]        # unit normal from the robot toward the other body


CONTACT_GAP_S = 0.1   # apart from an object for longer than this (sim time) ends a contact episode


@dataclass
class ContactEpisodes:
    """Collision onsets as contact episodes: a touch of an object is a new collision only when the robot
    has not touched it for more than `gap_s` (a push into a wall flickers from step to step)."""

    gap_s: float = CONTACT_GAP_S
    last: dict[str, float] = field(default_factory=dict)   # object -> sim time it was last touched

    def onsets(self, t: float, touching: Iterable[str]) -> list[str]:
        """The objects touched at `t` that begin a new episode, sorted; every touch is remembered."""
        names = sorted(set(touching))
        new = [nm for nm in names if t - self.last.get(nm, -math.inf) > self.gap_s]
        for nm in names:
            self.last[nm] = t
        return new


@dataclass(frozen=True)
class Touch:
    """A robot-hazard contact row of this step: which row of `data.contact`, and which side the robot is."""

    row: int
    robot_first: bool


def robot_touches(data: mujoco.MjData, robot: set[int], hazards: dict[int, str]) -> dict[str, Touch]:
    """Hazards the robot touches after this step, each with its first contact row."""
    out: dict[str, Touch] = {}
    if not data.ncon:
        return out
    flat = data.contact.geom.ravel().tolist()  # plain ints: much cheaper than numpy rows
    for i in range(0, len(flat), 2):
        g1, g2 = flat[i], flat[i + 1]
        if g1 in robot and g2 in hazards:
            out.setdefault(hazards[g2], Touch(i // 2, True))
        elif g2 in robot and g1 in hazards:
            out.setdefault(hazards[g1], Touch(i // 2, False))
    return out


def normal_toward_other(data: mujoco.MjData, touch: Touch) -> tuple[float, float]:
    """The contact normal in the floor plane, pointing from the robot to the other geom.

    MuJoCo's contact normal (the first row of `frame`) points from geom1 to geom2.
    """
    frame = data.contact.frame[touch.row]
    sign = 1.0 if touch.robot_first else -1.0
    nx, ny = sign * float(frame[0]), sign * float(frame[1])
    norm = math.hypot(nx, ny)
    return (nx / norm, ny / norm) if norm > 1e-9 else (0.0, 0.0)
