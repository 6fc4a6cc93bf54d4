"""Hand-made `cerebra.v1.Arena` messages for tests: planning, the expert, eval plots."""

from __future__ import annotations

from collections.abc import Sequence

from cerebra.common.robot import MOBILE_BASE
from cerebra.v1 import sim_pb2

Point = tuple[float, float]


def make_box(name: str, x: float, y: float, half_x: float, half_y: float, yaw: float = 0.0,
             moving: bool = False) -> sim_pb2.Shape:
    return sim_pb2.Shape(name=name, kind=sim_pb2.Shape.BOX, x=x, y=y, yaw=yaw, half_x=half_x, half_y=half_y,
                         moving=moving)


def make_cylinder(name: str, x: float, y: float, radius: float, moving: bool = False) -> sim_pb2.Shape:
    return sim_pb2.Shape(name=name, kind=sim_pb2.Shape.CYLINDER, x=x, y=y, radius=radius, moving=moving)


def make_arena(half_x: float, half_y: float, start: tuple[float, float, float], target: Point,
               obstacles: Sequence[sim_pb2.Shape] = (), inner_walls: Sequence[sim_pb2.Shape] = (),
               wall_thickness: float = 0.05, robot_radius: float = MOBILE_BASE.robot_radius,
               target_radius: float = 0.10, scenario: str = "test", time_limit_s: float = 60.0) -> sim_pb2.Arena:
    """Four outer walls just outside the floor plus what is given."""
    t = wall_thickness
    walls = [
        make_box("wall_north", 0.0, half_y + t, half_x + 2 * t, t),
        make_box("wall_south", 0.0, -half_y - t, half_x + 2 * t, t),
        make_box("wall_east", half_x + t, 0.0, t, half_y + 2 * t),
        make_box("wall_west", -half_x - t, 0.0, t, half_y + 2 * t),
        *inner_walls,
    ]
    return sim_pb2.Arena(
        scenario=scenario, half_x=half_x, half_y=half_y, walls=walls, obstacles=list(obstacles),
        target=make_cylinder("target", target[0], target[1], target_radius),
        start=sim_pb2.Pose2D(x=start[0], y=start[1], yaw=start[2]), robot_radius=robot_radius,
        time_limit_s=time_limit_s, control_period_s=0.1)
