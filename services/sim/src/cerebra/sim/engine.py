"""The simulation engine: physics thread (realtime) or per-twist stepping (lockstep), a render thread,
and fan-out of observations to any number of subscribers (broadcast.py).

Threads: gRPC handlers and the realtime physics thread touch the World only under
`_lock`; the single render thread owns the GL context and builds every observation
(lidar + camera + JPEG) from a Snapshot on its own MjData, so rendering never
runs on (or slows) the physics thread.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import mujoco

from cerebra.common.robot import MOBILE_BASE
from cerebra.sim import metrics, scenarios
from cerebra.sim.actions import TwistError, clip_action
from cerebra.sim.broadcast import Broadcaster
from cerebra.sim.contacts import Contact
from cerebra.sim.frames import KINDS, Plan
from cerebra.sim.render import CameraRenderer
from cerebra.sim.world import ANGLE_INCREMENT, AT_REST_V, AT_REST_W, N_RAYS, Snapshot, World, quat_yaw
from cerebra.v1 import sim_pb2

log = logging.getLogger("cerebra.sim.engine")
_REALTIME_TICK_S = 0.01  # physics thread wakes every 10 ms and catches up to the wall clock
_OBS_WAKE_SLACK_S = 0.0001  # wake this much after an observation's due time (never a step short of it)
_MAX_CATCHUP_S = 0.25  # further behind than this and the sim drops time instead of racing
_MAX_COLLISIONS = 10000
LOCKSTEP_BACKLOG = 1000  # observations (100 s of sim time)
CAMERA = "front"  # the mobile base's one camera


@dataclass
class EngineConfig:
    clock: str = "lockstep"
    width: int = 320
    height: int = 240
    camera_hz: float = 10.0
    lidar_hz: float = 10.0
    physics_hz: float = 500.0
    jpeg_quality: int = 80
    twist_timeout_s: float = 0.5
    obs_latency_s: float = 0.0   # realtime: fixed capture-to-publish latency (see SimSettings.obs_latency_ms)


def _shape_pb(s: scenarios.Shape, x: float | None = None, y: float | None = None) -> sim_pb2.Shape:
    kind = sim_pb2.Shape.CYLINDER if s.kind == "cylinder" else sim_pb2.Shape.BOX
    return sim_pb2.Shape(name=s.name, kind=kind, x=s.x if x is None else x, y=s.y if y is None else y, yaw=s.yaw,
                         half_x=s.half_x, half_y=s.half_y, radius=s.radius, moving=s.moving)


def _collision_pb(c: Contact) -> sim_pb2.Collision:
    return sim_pb2.Collision(sim_time=c.sim_time, robot_vx=c.robot_v[0], robot_vy=c.robot_v[1], other_vx=c.other_v[0],
                             other_vy=c.other_v[1], normal_x=c.normal[0], normal_y=c.normal[1],
                             **{"with": c.name})


def mobile_robot_spec(width: int, height: int) -> sim_pb2.RobotSpec:
    """GetRobotSpec of the mobile base: a 2-D action [linear_x, angular_z] within MOBILE_BASE's limits."""
    lin, ang = MOBILE_BASE.max_lin, MOBILE_BASE.max_ang
    action = sim_pb2.ActionSpec(dim=2, names=["linear_x", "angular_z"], low=[-lin, -ang], high=[lin, ang],
                                control_period_s=0.1)
    return sim_pb2.RobotSpec(kind=MOBILE_BASE.kind, name="turtlebot3_waffle", action=action,
                             cameras=[sim_pb2.CameraSpec(name=CAMERA, width=width, height=height)],
                             scenarios=list(scenarios.SCENARIOS))


class MobileEngine:
    kind = MOBILE_BASE.kind
    scenario_names = tuple(scenarios.SCENARIOS)

    def __init__(self, cfg: EngineConfig, scenario: str = "stage1", seed: int = 0) -> None:
        self.cfg = cfg
        self._lock = threading.RLock()
        # Lockstep runs as fast as the cerebellum ticks: a recorder (eval, record) that falls behind for a
        # moment would miss observations; image-less subscribers get every one (up to LOCKSTEP_BACKLOG unread).
        self.broadcaster = Broadcaster(LOCKSTEP_BACKLOG if cfg.clock == "lockstep" else 0, (CAMERA,))
        metrics.zero_labelled_counters(scenarios.SCENARIOS)
        metrics.zero_frame_counters((CAMERA,), KINDS)
        self._render_pool = ThreadPoolExecutor(1, thread_name_prefix="sim-render")
        self._renderer: CameraRenderer | None = None
        self._render_pool.submit(self._init_renderer).result()
        # Render-thread state.
        self._rworld: World | None = None
        self._rdata: mujoco.MjData | None = None
        self._next_frame = 0.0
        self._frame: sim_pb2.CameraFrame | None = None
        self._seq = 0
        self._render_future: Future | None = None
        # Physics state.
        self._last_twist_mono = time.monotonic()
        self._rtf_window = (time.monotonic(), 0.0)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._anchor = (time.monotonic(), 0.0)
        self._next_obs = 0.0
        self.world: World
        self.episode_id = ""
        self.reset(scenario, seed)

    # --- lifecycle ----------------------------------------------------------------------------
    def _init_renderer(self) -> None:
        self._renderer = CameraRenderer(self.cfg.width, self.cfg.height)

    def start(self) -> None:
        if self.cfg.clock == "realtime" and self._thread is None:
            self._thread = threading.Thread(target=self._realtime_loop, name="sim-physics", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.broadcaster.close()
        if self._renderer is not None:
            self._render_pool.submit(self._renderer.close).result(timeout=5)
            self._renderer = None
        self._render_pool.shutdown(wait=True)

    # --- commands -----------------------------------------------------------------------------
    def reset(self, scenario: str, seed: int) -> sim_pb2.Arena:
        """New episode; raises ValueError for an unknown scenario. Lockstep publishes the first observation."""
        layout = scenarios.generate(scenario or self.world.layout.scenario, seed)  # outside the lock: physics runs on
        return self.load(layout)

    def load(self, layout: scenarios.Layout) -> sim_pb2.Arena:
        """Start an episode on a given layout (reset, and tests with hand-made arenas)."""
        with self._lock:
            scenario, seed = layout.scenario, layout.seed
            self.world = World(layout, self.cfg.width, self.cfg.height, self.cfg.physics_hz)
            self.episode_id = f"{scenario}-{seed}-{uuid.uuid4().hex[:8]}"
            self._last_twist_mono = time.monotonic()
            self._anchor = self._rtf_window = (time.monotonic(), 0.0)
            self._next_obs = 0.0
            metrics.RESETS.labels(scenario=scenario).inc()
            metrics.zero_collisions(s.name for s in self.world.hazards())
            metrics.SIM_TIME.set(0.0)
            log.info("episode %s: start %s target (%.2f, %.2f), %d obstacles", self.episode_id,
                     tuple(round(v, 2) for v in layout.start), layout.target.x, layout.target.y,
                     len(layout.obstacles))
            if self.cfg.clock == "lockstep":
                self._publish_sync()
            return self.arena()

    def send_twist(self, lin: float, ang: float) -> sim_pb2.TwistAck:
        """Clamp and apply; lockstep advances one control period and publishes one observation."""
        if not (math.isfinite(lin) and math.isfinite(ang)):
            metrics.TWISTS.labels(result="invalid").inc()
            raise TwistError(f"twist must be finite, got linear_x={lin!r} angular_z={ang!r}")
        max_lin, max_ang = MOBILE_BASE.max_lin, MOBILE_BASE.max_ang
        cl, ca = min(max(lin, -max_lin), max_lin), min(max(ang, -max_ang), max_ang)
        clamped = (cl, ca) != (lin, ang)
        metrics.TWISTS.labels(result="clamped" if clamped else "ok").inc()
        with self._lock:
            w = self.world
            w.set_twist(cl, ca)
            self._last_twist_mono = time.monotonic()
            if self.cfg.clock == "lockstep":
                self._step(w, w.steps_per_period)
                seq = self._publish_sync()
            else:
                seq = self._seq
            return sim_pb2.TwistAck(linear_x=cl, angular_z=ca, clamped=clamped, sim_time=float(w.data.time), seq=seq)

    def send_action(self, values: list[float]) -> sim_pb2.ActionAck:
        """SendAction on the mobile base: [linear_x, angular_z] clipped to the spec, then a twist."""
        spec = mobile_robot_spec(self.cfg.width, self.cfg.height).action
        applied, clipped = clip_action(values, spec.low, spec.high)
        ack = self.send_twist(*applied)
        return sim_pb2.ActionAck(values=applied, clipped=clipped, sim_time=ack.sim_time, seq=ack.seq)

    def robot_spec(self) -> sim_pb2.RobotSpec:
        return mobile_robot_spec(self.cfg.width, self.cfg.height)

    def _step(self, w: World, n: int) -> None:
        t0 = time.perf_counter()
        for c in w.step(n):
            metrics.COLLISIONS.labels(object=c.name).inc()
            log.info("collision with %s at t=%.2f", c.name, c.sim_time)
        if len(w.collisions) > _MAX_COLLISIONS:
            del w.collisions[: len(w.collisions) - _MAX_COLLISIONS]
        metrics.STEP_SECONDS.observe((time.perf_counter() - t0) / n)
        now = time.monotonic()
        wall0, sim0 = self._rtf_window
        if now - wall0 >= 1.0:
            metrics.REAL_TIME_FACTOR.set((w.data.time - sim0) / (now - wall0) if w.data.time >= sim0 else 0.0)
            self._rtf_window = (now, float(w.data.time))
        metrics.SIM_TIME.set(float(w.data.time))

    def _publish_sync(self) -> int:
        snap = self.world.snapshot(self.episode_id)
        return self._render_pool.submit(self._publish, snap).result()

    # --- realtime -----------------------------------------------------------------------------
    def _realtime_loop(self) -> None:
        obs_period = 1.0 / self.cfg.lidar_hz
        while not self._stop.is_set():
            tick_start = time.monotonic()
            with self._lock:
                w = self.world
                dt = w.model.opt.timestep
                if w.twist != (0.0, 0.0) and tick_start - self._last_twist_mono > self.cfg.twist_timeout_s:
                    w.set_twist(0.0, 0.0)
                    metrics.WATCHDOG_STOPS.inc()
                    log.info("watchdog: no twist for %.2fs, wheels stopped", self.cfg.twist_timeout_s)
                wall0, sim0 = self._anchor
                behind = sim0 + (tick_start - wall0) - w.data.time
                if behind > _MAX_CATCHUP_S:
                    self._anchor = (tick_start, float(w.data.time))
                    behind = 0.0
                n = int(behind / dt + 1e-9)
                if self._next_obs < w.data.time - obs_period:  # fell behind (reset, overload): resync
                    self._next_obs = float(w.data.time)
                while True:
                    # Step exactly up to the next observation time, so observations sit on a 1/lidar_hz grid.
                    due = max(0, math.ceil((self._next_obs - w.data.time) / dt - 1e-6))
                    if due == 0:
                        self._observe_async(w)
                        self._next_obs += obs_period
                        continue
                    if n == 0:
                        break
                    k = min(n, due)
                    self._step(w, k)
                    n -= k
                wall0, sim0 = self._anchor
                obs_wall = wall0 + (self._next_obs - sim0)   # when the next observation falls due
            # Wake at the next physics tick or exactly when the next observation falls due, whichever is
            # first: observations then leave on their 1/lidar_hz wall-clock grid instead of up to a tick late.
            wake = min(tick_start + _REALTIME_TICK_S, obs_wall + _OBS_WAKE_SLACK_S)
            self._stop.wait(max(0.0, wake - time.monotonic()))

    def _observe_async(self, w: World) -> None:
        """Hand a snapshot to the render thread, or drop this observation if it is still busy."""
        if self._render_future is not None and not self._render_future.done():
            metrics.FRAMES_DROPPED.inc()
        else:
            self._render_future = self._render_pool.submit(self._publish, w.snapshot(self.episode_id))

    # --- observations (render thread) ----------------------------------------------------------
    def _publish(self, snap: Snapshot) -> int:
        # Which subscribers need the camera in this observation (an episode's first: everyone's).
        plan = self.broadcaster.plan(self._seq + 1, snap.world is not self._rworld)
        obs = self.build_observation(snap, plan)
        if self.cfg.clock == "realtime" and self.cfg.obs_latency_s > 0:
            # A fixed pipeline latency: leave at capture time + latency, not whenever the render ends.
            wall0, sim0 = self._anchor
            latency = min(self.cfg.obs_latency_s, 0.5 / self.cfg.lidar_hz)
            delay = wall0 + (snap.time - sim0) + latency - time.monotonic()
            if 0 < delay <= latency:
                time.sleep(delay)
        self._seq += 1
        obs.seq = self._seq
        self.broadcaster.publish(obs)
        metrics.OBSERVATIONS.inc()
        return self._seq

    def build_observation(self, snap: Snapshot, plan: Plan | None = None) -> sim_pb2.Observation:
        """The observation of `snap`. The camera renders at the camera rate for FRAMES_ALL subscribers
        (all of them without a `plan`) and whenever another subscriber needs it at this step."""
        w = snap.world
        if w is not self._rworld:
            self._rworld, self._rdata = w, mujoco.MjData(w.model)
            self._next_frame, self._frame = 0.0, None
        d = self._rdata
        assert d is not None and self._renderer is not None
        d.qpos[:] = snap.qpos
        d.mocap_pos[:] = snap.mocap_pos
        d.mocap_quat[:] = snap.mocap_quat
        mujoco.mj_kinematics(w.model, d)
        mujoco.mj_camlight(w.model, d)
        yaw = quat_yaw(snap.qpos[3:7])
        t0 = time.perf_counter()
        ranges = w.lidar(d, yaw)
        metrics.LIDAR_SECONDS.observe(time.perf_counter() - t0)
        period = 1.0 / self.cfg.camera_hz
        # A quarter period of slack absorbs the physics-step jitter of realtime observation times.
        on_rate = self._frame is None or snap.time >= self._next_frame - 0.25 * period
        wanted = plan is not None and CAMERA in plan.render
        if on_rate and (plan is None or plan.rate):
            nxt = self._next_frame + period
            self._next_frame = nxt if self._frame is not None and nxt > snap.time else snap.time + period
            wanted = True
        if wanted:
            self._frame = self._render(w, d, snap.time)
        v, omega = w.velocity(snap.qpos, snap.qvel)
        scan = sim_pb2.LaserScan(angle_min=0.0, angle_max=(N_RAYS - 1) * ANGLE_INCREMENT,
                                 angle_increment=ANGLE_INCREMENT, range_min=MOBILE_BASE.range_min,
                                 range_max=MOBILE_BASE.range_max,
                                 ranges=ranges.tolist(), stamp=snap.time)
        odom = sim_pb2.Odometry(x=float(snap.qpos[0]), y=float(snap.qpos[1]), yaw=yaw, v=v, omega=omega,
                                stamp=snap.time)
        return sim_pb2.Observation(sim_time=snap.time, episode_id=snap.episode_id, frame=self._frame, scan=scan,
                                   odom=odom)

    def _render(self, w: World, d: mujoco.MjData, stamp: float) -> sim_pb2.CameraFrame:
        assert self._renderer is not None
        t0 = time.perf_counter()
        rgb = self._renderer.render(w.model, d, w.cam_id)
        t1 = time.perf_counter()
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, self.cfg.jpeg_quality])
        metrics.RENDER_SECONDS.observe(t1 - t0)
        metrics.ENCODE_SECONDS.observe(time.perf_counter() - t1)
        metrics.FRAMES_RENDERED.labels(camera=CAMERA).inc()
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        return sim_pb2.CameraFrame(jpeg=jpeg.tobytes(), width=self.cfg.width, height=self.cfg.height, stamp=stamp,
                                   name=CAMERA)

    # --- queries ------------------------------------------------------------------------------
    def arena(self) -> sim_pb2.Arena:
        with self._lock:
            lay = self.world.layout
            return sim_pb2.Arena(
                scenario=lay.scenario, seed=lay.seed, episode_id=self.episode_id, half_x=lay.half_x,
                half_y=lay.half_y, walls=[_shape_pb(s) for s in lay.walls],
                obstacles=[_shape_pb(s, *s.pos_at(0.0)) for s in lay.obstacles], target=_shape_pb(lay.target),
                start=sim_pb2.Pose2D(x=lay.start[0], y=lay.start[1], yaw=lay.start[2]),
                robot_radius=MOBILE_BASE.robot_radius, time_limit_s=lay.time_limit_s,
                control_period_s=self.world.steps_per_period * self.world.model.opt.timestep)

    def ground_truth(self) -> sim_pb2.GroundTruth:
        with self._lock:
            w = self.world
            lay = w.layout
            x, y, yaw = w.pose()
            v, omega = w.velocity()
            dist = w.distance_to_target()
            within = dist <= MOBILE_BASE.reach_m
            at_rest = abs(v) < AT_REST_V and abs(omega) < AT_REST_W
            return sim_pb2.GroundTruth(
                episode_id=self.episode_id, scenario=lay.scenario, seed=lay.seed, sim_time=float(w.data.time),
                robot=sim_pb2.Pose2D(x=x, y=y, yaw=yaw),
                target=sim_pb2.Pose2D(x=lay.target.x, y=lay.target.y), distance_to_target=dist,
                within_reach=within, at_rest=at_rest, reached=within and at_rest,
                collisions=[_collision_pb(c) for c in w.collisions],
                path_length=w.path_length, reach=MOBILE_BASE.reach_m,
                obstacles=[_shape_pb(s, px, py) for s, px, py in w.obstacle_poses()], speed=abs(v))

    @property
    def latest_seq(self) -> int:
        return self._seq
