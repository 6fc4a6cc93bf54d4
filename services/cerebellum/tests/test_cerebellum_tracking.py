"""Motion-aware safety, without processes: scan clusters tracked in the odometry frame, and the
controller yielding to / evading a moving obstacle (a small kinematic world: unicycle robot,
cylinders moving at constant velocity, walls; the scan is ray cast from the robot's pose)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from cerebellum_helpers import cast

from cerebra.cerebellum.actions import Cmd
from cerebra.cerebellum.control import Controller, Source, TickInput
from cerebra.cerebellum.pose import Pose
from cerebra.cerebellum.safety import clearance, moving_clearance
from cerebra.cerebellum.scan import ScanView, digest_scan
from cerebra.cerebellum.settings import CerebellumSettings
from cerebra.cerebellum.tracking import Tracker

DT = 0.1


def cfg(**kw: Any) -> CerebellumSettings:
    return CerebellumSettings.model_validate(kw)


@dataclass
class World:
    """A robot pose, moving cylinders (x, y, r, vx, vy) and wall segments, all in the odometry frame."""

    pose: Pose = field(default_factory=lambda: Pose(0.0, 0.0, 0.0, 0.0))
    cylinders: list[list[float]] = field(default_factory=list)
    walls: list[tuple[tuple[float, float], tuple[float, float]]] = field(default_factory=list)

    def _local(self, x: float, y: float) -> tuple[float, float]:
        p = self.pose
        dx, dy = x - p.x, y - p.y
        c, s = math.cos(p.yaw), math.sin(p.yaw)
        return c * dx + s * dy, -s * dx + c * dy

    def scan(self) -> ScanView:
        segs = [(self._local(*a), self._local(*b)) for a, b in self.walls]
        circ = [(*self._local(x, y), r) for x, y, r, _, _ in self.cylinders]
        return digest_scan(cast(segs, circ), 0.0, 2 * math.pi / 360, 0.12, 3.5, self.pose.stamp)

    def clearance(self) -> float:
        """Least clearance of the footprint to any cylinder (negative or zero = contact)."""
        out = math.inf
        for x, y, r, _, _ in self.cylinders:
            lx, ly = self._local(x, y)
            out = min(out, float(clearance(np.array([lx]), np.array([ly]))[0]) - r)
        return out

    def step(self, cmd: Cmd) -> None:
        p, v, w = self.pose, cmd.lin, cmd.ang
        th = p.yaw + w * DT
        if abs(w) > 1e-9:
            x = p.x + v / w * (math.sin(th) - math.sin(p.yaw))
            y = p.y - v / w * (math.cos(th) - math.cos(p.yaw))
        else:
            x, y = p.x + v * DT * math.cos(p.yaw), p.y + v * DT * math.sin(p.yaw)
        self.pose = Pose(x, y, th, p.stamp + DT)
        for c in self.cylinders:
            c[0] += c[3] * DT
            c[1] += c[4] * DT


def drive(world: World, ctl: Controller, brain: Cmd, seconds: float) -> tuple[float, list[Any]]:
    """Run the controller in the world: (least clearance seen, the decisions)."""
    least, decisions = math.inf, []
    for _ in range(int(round(seconds / DT))):
        d = ctl.step(TickInput(world.pose.stamp, True, world.scan(), 0.0, 0.0, brain, lambda: False, world.pose))
        decisions.append(d)
        world.step(d.cmd)
        least = min(least, world.clearance())
    return least, decisions


def track(world: World, ticks: int, cmd: Cmd) -> Any:
    """Feed `ticks` scans to a tracker while the robot drives `cmd`; the last tick's motion."""
    tr, m = Tracker(), None
    for _ in range(ticks):
        s = world.scan()
        m = tr.update(s.ranges, s.unit_vectors(), world.pose, s.stamp)
        world.step(cmd)
    return m


# ---- tracking ---------------------------------------------------------------------------------------------

def test_an_approaching_obstacle_gets_its_velocity_even_while_the_robot_turns():
    w = World(cylinders=[[1.5, 0.3, 0.14, -0.15, 0.0]])
    m = track(w, 15, Cmd(0.0, 0.5))
    assert not m.empty
    # Velocities are in the robot frame of the latest scan: rotate back to the odometry frame.
    yaw = w.pose.yaw - 0.5 * DT
    vx = math.cos(yaw) * m.velocities[:, 0] - math.sin(yaw) * m.velocities[:, 1]
    vy = math.sin(yaw) * m.velocities[:, 0] + math.cos(yaw) * m.velocities[:, 1]
    assert vx.mean() == pytest.approx(-0.15, abs=0.03) and vy.mean() == pytest.approx(0.0, abs=0.03)


def test_walls_and_a_still_obstacle_are_not_moving_while_the_robot_drives_past():
    w = World(cylinders=[[1.0, 0.6, 0.15, 0.0, 0.0]],
              walls=[((-3.0, -0.5), (3.0, -0.5)), ((3.0, -0.5), (3.0, 2.0)), ((-3.0, 1.2), (3.0, 1.2))])
    tr = Tracker()
    for _ in range(30):
        s = w.scan()
        assert tr.update(s.ranges, s.unit_vectors(), w.pose, s.stamp).empty
        w.step(Cmd(0.2, 0.1 * math.sin(w.pose.stamp)))


def test_predicted_clearance_of_head_on_crossing_and_receding_obstacles():
    pts = np.array([[0.6, 0.0]])
    head_on = moving_clearance(0.0, 0.0, pts, np.array([[-0.15, 0.0]]), 1.5)
    receding = moving_clearance(0.0, 0.0, pts, np.array([[0.15, 0.0]]), 1.5)
    backing = moving_clearance(-0.26, 0.0, pts, np.array([[-0.15, 0.0]]), 1.5)
    assert head_on < 0.35 and receding == math.inf and backing == math.inf
    crossing = moving_clearance(0.2, 0.0, np.array([[0.4, 0.6]]), np.array([[0.0, -0.4]]), 1.5)
    assert crossing < 0.05   # it meets the robot's path where the robot will be


# ---- the controller keeps clear of them -----------------------------------------------------------------

@pytest.mark.parametrize("moving", [True, False])
def test_robot_standing_still_backs_or_turns_away_from_a_head_on_obstacle(moving):
    world = World(cylinders=[[1.2, 0.05, 0.15, -0.15, 0.0]])
    least, decisions = drive(world, Controller(cfg(moving_obstacles=moving)), Cmd(0.0, 0.0), 8.0)
    if moving:
        assert least > 0.0 and any(d.intervention == "evade" for d in decisions)
    else:
        assert least <= 0.0   # without tracking the obstacle walks into the robot


@pytest.mark.parametrize("moving", [True, False])
def test_robot_driving_ahead_yields_to_an_obstacle_crossing_its_path(moving):
    world = World(cylinders=[[0.8, 1.0, 0.15, 0.0, -0.15]])
    least, decisions = drive(world, Controller(cfg(moving_obstacles=moving)), Cmd(0.2, 0.0), 10.0)
    if moving:
        assert least > 0.0
        assert any(d.intervention in ("yield", "evade") for d in decisions)
    else:
        assert least <= 0.0


def test_an_obstacle_moving_away_leaves_the_brain_command_alone():
    world = World(cylinders=[[0.9, 0.0, 0.15, 0.15, 0.0]])
    ctl = Controller(cfg(accel_lin=0, accel_ang=0))
    _, decisions = drive(world, ctl, Cmd(0.1, 0.0), 4.0)
    assert all(d.source is Source.BRAIN and d.cmd == Cmd(0.1, 0.0) for d in decisions)


def test_a_new_episode_forgets_the_tracks():
    world = World(cylinders=[[1.5, 0.0, 0.15, -0.15, 0.0]])
    ctl = Controller(cfg())
    drive(world, ctl, Cmd(0.0, 0.0), 1.0)
    assert ctl.tracker.tracks
    ctl.reset()
    assert not ctl.tracker.tracks and ctl.motion.empty


def rotated_box(cx: float, cy: float, hx: float, hy: float, yaw: float) -> list[Any]:
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(cx + c * x - s * y, cy + s * x + c * y) for x, y in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
    return [(pts[i], pts[(i + 1) % 4]) for i in range(4)]


@pytest.mark.parametrize("yaw", [0.0, 0.4, 0.8])
@pytest.mark.parametrize("cmd", [Cmd(0.2, 0.0), Cmd(0.2, 0.6), Cmd(0.0, 1.0)])
def test_still_boxes_are_not_moving_while_the_viewpoint_shows_other_faces(yaw, cmd):
    # A box's cluster centroid slides as faces and grazing corner rays come and go: not motion.
    w = World(walls=rotated_box(1.0, 0.5, 0.2, 0.15, yaw) + rotated_box(0.2, -0.8, 0.12, 0.2, -yaw)
              + [((-2.5, -2.0), (2.5, -2.0)), ((2.5, -2.0), (2.5, 2.0)), ((2.5, 2.0), (-2.5, 2.0)),
                 ((-2.5, 2.0), (-2.5, -2.0))],
              cylinders=[[-0.6, 0.9, 0.15, 0.0, 0.0]])
    tr = Tracker()
    for _ in range(60):
        s = w.scan()
        assert tr.update(s.ranges, s.unit_vectors(), w.pose, s.stamp).empty
        w.step(cmd)
