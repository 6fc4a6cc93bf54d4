"""The mobile base's physical facts, defined once for every service.

A TurtleBot3-Waffle-class differential drive robot. The sim builds the robot from these,
the cerebellum clips and checks against them, the brain and the CLI plan with them.
(The arm's spec will sit beside this one.)
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Footprint:
    """The body rectangle in the robot frame (x forward, y left), metres."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.x_min, self.x_max, self.y_min, self.y_max)

    @property
    def half_width(self) -> float:
        return max(-self.y_min, self.y_max)


@dataclass(frozen=True)
class MobileBaseSpec:
    kind: str                 # RobotSpec.kind
    max_lin: float            # m/s, |linear_x| limit
    max_ang: float            # rad/s, |angular_z| limit
    footprint: Footprint
    robot_radius: float       # circumscribed radius of the footprint, m
    hard_avoid_m: float       # the cerebellum's default front hard-avoid distance, m
    range_min: float          # lidar, m
    range_max: float          # lidar, m; a sector with no hit reads as this
    reach_m: float            # robot centre to target surface that counts as "reached", m


MOBILE_BASE = MobileBaseSpec(
    kind="mobile_base",
    max_lin=0.26,
    max_ang=1.82,
    footprint=Footprint(-0.205, 0.077, -0.155, 0.155),
    robot_radius=0.257,
    hard_avoid_m=0.40,
    range_min=0.12,
    range_max=3.5,
    reach_m=0.55,
)
