"""Collision onsets carry the physics state of the step they begin in: who moved into whom (eval blame)."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Iterator

import pytest

from cerebra.sim import scenarios
from cerebra.sim.engine import EngineConfig, MobileEngine
from cerebra.sim.scenarios import Layout, Shape
from cerebra.v1 import sim_pb2

HALF = 2.0


def layout(start: tuple[float, float, float], obstacles: list[Shape] | None = None) -> Layout:
    target = Shape("target", "cylinder", 1.7, 1.7, radius=scenarios.TARGET_RADIUS)
    return Layout("stage1", 0, HALF, HALF, start, target, scenarios._outer_walls(HALF, HALF), obstacles or [])


@pytest.fixture(scope="module")
def engine() -> Iterator[MobileEngine]:
    e = MobileEngine(EngineConfig(clock="lockstep", width=64, height=48))
    yield e
    e.stop()


def first_collision(engine: MobileEngine, lin: float, seconds: float) -> sim_pb2.Collision:
    for _ in range(round(seconds / 0.1)):
        engine.send_twist(lin, 0.0)
        collisions = engine.ground_truth().collisions
        if collisions:
            return collisions[0]
    raise AssertionError(f"no collision within {seconds} s")


def dot(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * bx + ay * by


def test_robot_driving_into_a_wall_is_the_one_moving(engine: MobileEngine) -> None:
    engine.load(layout((1.2, 0.0, 0.0)))  # facing the east wall (inner face at x = 2.0)
    c = first_collision(engine, 0.26, 6.0)
    assert getattr(c, "with") == "wall_east"
    assert math.hypot(c.normal_x, c.normal_y) == pytest.approx(1.0, abs=1e-6)
    assert c.normal_x == pytest.approx(1.0, abs=0.05), "normal from the robot toward the wall: +x"
    assert c.robot_vx == pytest.approx(0.26, abs=0.03) and abs(c.robot_vy) < 0.02
    assert dot(c.robot_vx, c.robot_vy, c.normal_x, c.normal_y) > 0.2, "the robot moved toward the wall"
    assert (c.other_vx, c.other_vy) == (0.0, 0.0)


def test_moving_obstacle_hitting_a_standing_robot_is_the_one_moving(engine: MobileEngine) -> None:
    # A cylinder sweeping along x through the robot's spot at 0.15 m/s peak, starting 1 m ahead of it:
    # x(t) = 0.2 + 0.8 cos(w t), moving toward the robot (-x) at close to its peak speed when it arrives.
    amp, speed = 0.8, 0.15
    mover = Shape("obstacle_0", "cylinder", 0.2, 0.0, radius=0.15, moving=True, amp=amp, direction=0.0,
                  period=2 * math.pi * amp / speed, phase=math.pi / 2)
    engine.load(layout((0.0, 0.0, 0.0), [mover]))
    c = first_collision(engine, 0.0, 15.0)
    assert getattr(c, "with") == "obstacle_0"
    assert math.hypot(c.robot_vx, c.robot_vy) < 0.02, "the robot stood still"
    assert c.other_vx < -0.1 and abs(c.other_vy) < 1e-6
    assert c.normal_x == pytest.approx(1.0, abs=0.05), "normal from the robot toward the obstacle: +x"
    assert dot(c.other_vx, c.other_vy, c.normal_x, c.normal_y) < -0.1, "the obstacle moved toward the robot"


def test_collision_physics_is_the_same_on_every_lockstep_run(engine: MobileEngine) -> None:
    runs = []
    for _ in range(2):
        engine.load(layout((1.2, 0.3, 0.3)))  # hits the east wall at an angle
        runs.append(first_collision(engine, 0.26, 8.0))
    assert runs[0] == runs[1]
    c = runs[0]
    assert c.normal_x == pytest.approx(1.0, abs=0.05) and c.robot_vy > 0.03  # sliding along it too


def test_one_push_into_a_wall_is_one_collision(engine: MobileEngine) -> None:
    """Pressing on into the wall at an angle for 3 s makes the contact flicker from step to step (today: 12
    onsets within 0.4 s); it is one contact episode."""
    from cerebra.sim import metrics

    engine.load(layout((1.5, 0.0, 0.6)))
    before = metrics.COLLISIONS.labels(object="wall_east")._value.get()
    for _ in range(60):
        engine.send_twist(0.26, 0.0)
    names = [getattr(c, "with") for c in engine.ground_truth().collisions]
    assert names == ["wall_east"], names
    assert metrics.COLLISIONS.labels(object="wall_east")._value.get() - before == 1


def test_contact_episodes_end_only_after_a_gap() -> None:
    from cerebra.sim.contacts import CONTACT_GAP_S, ContactEpisodes

    ep = ContactEpisodes()
    assert ep.onsets(0.0, {"wall"}) == ["wall"]
    assert ep.onsets(0.002, set()) == [] and ep.onsets(0.004, {"wall"}) == []        # a flicker: same episode
    assert ep.onsets(0.004 + CONTACT_GAP_S + 0.01, {"wall", "target"}) == ["target", "wall"]   # apart long enough
