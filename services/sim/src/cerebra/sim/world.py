"""One episode's MuJoCo model and data: robot drive, physics steps, lidar, contacts, ground truth.

Not thread-safe: the engine serialises every call under its lock. Import only after
MUJOCO_GL is set (the engine and server do that).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from cerebra.common.robot import MOBILE_BASE
from cerebra.sim import scenarios
from cerebra.sim.contacts import Contact, ContactEpisodes, normal_toward_other, robot_touches
from cerebra.sim.scenarios import Layout, Shape

WHEEL_RADIUS = 0.033
WHEEL_SEPARATION = 0.287
N_RAYS = 360
ANGLE_INCREMENT = 2 * math.pi / N_RAYS
AT_REST_V = 0.02
AT_REST_W = 0.05
_BASE_Z = 0.033


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def quat_yaw(q: np.ndarray) -> float:
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclass
class Snapshot:
    """What the render thread needs to build one observation, copied from the physics data."""

    world: World
    time: float
    qpos: np.ndarray
    qvel: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    episode_id: str


class World:
    """Model + data for one layout; element ids looked up once by name."""

    def __init__(self, layout: Layout, width: int = 320, height: int = 240, physics_hz: float = 500.0) -> None:
        self.layout = layout
        xml = scenarios.layout_xml(layout, width, height)
        self.model = mujoco.MjModel.from_xml_string(xml, {"robot.xml": scenarios.robot_xml()})
        m = self.model
        m.opt.timestep = 1.0 / physics_hz
        self.data = mujoco.MjData(m)
        name = mujoco.mjtObj
        self.base_id = mujoco.mj_name2id(m, name.mjOBJ_BODY, "base")
        self.cam_id = mujoco.mj_name2id(m, name.mjOBJ_CAMERA, "front")
        self.lidar_site = mujoco.mj_name2id(m, name.mjOBJ_SITE, "lidar")
        self.act_left = mujoco.mj_name2id(m, name.mjOBJ_ACTUATOR, "wheel_left")
        self.act_right = mujoco.mj_name2id(m, name.mjOBJ_ACTUATOR, "wheel_right")
        robot_bodies = {self.base_id, mujoco.mj_name2id(m, name.mjOBJ_BODY, "wheel_left"),
                        mujoco.mj_name2id(m, name.mjOBJ_BODY, "wheel_right")}
        self.robot_geom = np.isin(m.geom_bodyid, list(robot_bodies))
        self._robot_set = {int(g) for g in np.nonzero(self.robot_geom)[0]}
        self.hazard_names: dict[int, str] = {}
        self.hazard_shapes: dict[str, Shape] = {}
        for s in self.hazards():
            self.hazard_names[mujoco.mj_name2id(m, name.mjOBJ_GEOM, s.name)] = s.name
            self.hazard_shapes[s.name] = s
        self.moving = [o for o in layout.obstacles if o.moving]
        self.mocap_ids = [int(m.body_mocapid[mujoco.mj_name2id(m, name.mjOBJ_BODY, o.name)]) for o in self.moving]
        self.ray_dirs = np.arange(N_RAYS) * ANGLE_INCREMENT
        self.geomgroup = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # walls, obstacles, target only
        self._ray_geom = np.zeros(N_RAYS, dtype=np.int32)
        self._ray_dist = np.zeros(N_RAYS, dtype=np.float64)
        self.steps_per_period = round(scenarios.CONTROL_PERIOD_S / m.opt.timestep)
        # Episode state.
        self.touching: set[str] = set()
        self.episodes = ContactEpisodes()     # collisions are contact episodes, not every flicker
        self.collisions: list[Contact] = []
        self.path_length = 0.0
        self.twist = (0.0, 0.0)
        sx, sy, syaw = layout.start
        self.data.qpos[0:3] = (sx, sy, _BASE_Z)
        self.data.qpos[3:7] = yaw_quat(syaw)
        self._update_mocap()
        mujoco.mj_forward(m, self.data)
        self._last_xy = (sx, sy)

    # --- drive --------------------------------------------------------------------------------
    def set_twist(self, lin: float, ang: float) -> None:
        """Differential drive: wheel speeds from the body twist."""
        self.twist = (lin, ang)
        half = WHEEL_SEPARATION / 2
        self.data.ctrl[self.act_left] = (lin - ang * half) / WHEEL_RADIUS
        self.data.ctrl[self.act_right] = (lin + ang * half) / WHEEL_RADIUS

    def _update_mocap(self) -> None:
        t = self.data.time
        for o, k in zip(self.moving, self.mocap_ids, strict=True):
            x, y = o.pos_at(t)
            self.data.mocap_pos[k, 0] = x
            self.data.mocap_pos[k, 1] = y

    def hazards(self) -> list[Shape]:
        """Everything the robot can collide with: walls, obstacles and the target."""
        lay = self.layout
        return [*lay.walls, *lay.obstacles, lay.target]

    def step(self, n: int) -> list[Contact]:
        """Advance n physics steps; returns the collision onsets (objects newly touched), in order."""
        m, d = self.model, self.data
        new: list[Contact] = []
        robot, hazards = self._robot_set, self.hazard_names
        qpos, qvel = d.qpos, d.qvel
        for _ in range(n):
            if self.moving:
                self._update_mocap()
            t0, vx, vy = d.time, qvel[0], qvel[1]  # the state entering the step, for the onsets' velocities
            mujoco.mj_step(m, d)
            x, y = float(qpos[0]), float(qpos[1])
            lx, ly = self._last_xy
            self.path_length += math.hypot(x - lx, y - ly)
            self._last_xy = (x, y)
            touches = robot_touches(d, robot, hazards)
            if touches:
                for nm in self.episodes.onsets(float(d.time), touches):
                    onset = Contact(float(d.time), nm, (float(vx), float(vy)),
                                    self.hazard_shapes[nm].vel_at(float(t0)), normal_toward_other(d, touches[nm]))
                    self.collisions.append(onset)
                    new.append(onset)
            self.touching = set(touches)
        return new

    # --- state --------------------------------------------------------------------------------
    def snapshot(self, episode_id: str) -> Snapshot:
        d = self.data
        return Snapshot(self, float(d.time), d.qpos.copy(), d.qvel.copy(), d.mocap_pos.copy(),
                        d.mocap_quat.copy(), episode_id)

    def pose(self) -> tuple[float, float, float]:
        q = self.data.qpos
        return float(q[0]), float(q[1]), quat_yaw(q[3:7])

    def velocity(self, qpos: np.ndarray | None = None, qvel: np.ndarray | None = None) -> tuple[float, float]:
        """(v forward, omega): the free joint's linear velocity is in world axes, angular in body axes."""
        qpos = self.data.qpos if qpos is None else qpos
        qvel = self.data.qvel if qvel is None else qvel
        yaw = quat_yaw(qpos[3:7])
        v = float(qvel[0]) * math.cos(yaw) + float(qvel[1]) * math.sin(yaw)
        return v, float(qvel[5])

    def distance_to_target(self) -> float:
        x, y, _ = self.pose()
        t = self.layout.target
        return max(math.hypot(x - t.x, y - t.y) - t.radius, 0.0)

    def obstacle_poses(self) -> list[tuple[scenarios.Shape, float, float]]:
        t = float(self.data.time)
        return [(o, *o.pos_at(t)) for o in self.layout.obstacles]

    # --- sensors (on any MjData of this model, usually the render thread's copy) ---------------
    def lidar(self, data: mujoco.MjData, yaw: float) -> np.ndarray:
        """360 horizontal rays from the lidar site, robot body excluded (CONTRACTS.md convention)."""
        ang = self.ray_dirs + yaw
        vec = np.empty((N_RAYS, 3))
        vec[:, 0] = np.cos(ang)
        vec[:, 1] = np.sin(ang)
        vec[:, 2] = 0.0
        pnt = data.site_xpos[self.lidar_site].copy()
        mujoco.mj_multiRay(self.model, data, pnt, vec.reshape(-1), self.geomgroup, 1, self.base_id,
                           self._ray_geom, self._ray_dist, None, N_RAYS, MOBILE_BASE.range_max)
        r = self._ray_dist.astype(np.float32)
        r[(self._ray_geom < 0) | (r > MOBILE_BASE.range_max)] = np.inf
        np.maximum(r, MOBILE_BASE.range_min, out=r)
        return r
