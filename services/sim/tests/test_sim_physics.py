"""Real MuJoCo, in process: drive accuracy, lidar and camera geometry, collisions, determinism."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from cerebra.sim import scenarios
from cerebra.sim.engine import EngineConfig, MobileEngine
from cerebra.sim.scenarios import Layout, Shape
from cerebra.v1 import sim_pb2


def make_layout(start: tuple[float, float, float], target: tuple[float, float],
                obstacles: list[Shape] | None = None, half: float = 2.0) -> Layout:
    return Layout("stage1", 0, half, half, start, Shape("target", "cylinder", *target, radius=scenarios.TARGET_RADIUS),
                  scenarios._outer_walls(half, half), obstacles or [])


@pytest.fixture(scope="module")
def engine() -> Iterator[MobileEngine]:
    e = MobileEngine(EngineConfig(clock="lockstep"))
    yield e
    e.stop()


def latest(engine: MobileEngine) -> sim_pb2.Observation:
    sub = engine.broadcaster.subscribe(False)
    obs = sub.get(timeout=1.0)
    engine.broadcaster.unsubscribe(sub)
    assert obs is not None
    return obs


def drive(engine: MobileEngine, lin: float, ang: float, seconds: float) -> list[sim_pb2.Observation]:
    out = []
    for _ in range(round(seconds / 0.1)):
        engine.send_twist(lin, ang)
        out.append(latest(engine))
    return out


@pytest.mark.parametrize("lin", [0.1, 0.26, -0.2])
def test_straight_driving_matches_twist(engine: MobileEngine, lin: float) -> None:
    engine.load(make_layout((-1.0 if lin > 0 else 1.0, 0.0, 0.0), (1.7, 1.7)))
    drive(engine, lin, 0.0, 0.5)  # spin up
    a = latest(engine).odom
    b = drive(engine, lin, 0.0, 2.0)[-1].odom
    dist = (b.x - a.x) * math.copysign(1, lin)
    assert dist == pytest.approx(abs(lin) * 2.0, rel=0.03)
    assert b.v == pytest.approx(lin, rel=0.03)
    assert abs(b.y - a.y) < 0.005 and abs(b.yaw) < 0.01  # no drift


@pytest.mark.parametrize(("lin", "ang"), [(0.0, 1.0), (0.0, -1.82), (0.15, 0.6)])
def test_turning_matches_twist(engine: MobileEngine, lin: float, ang: float) -> None:
    engine.load(make_layout((0.0, 0.0, 0.0), (1.7, 1.7)))
    drive(engine, lin, ang, 0.5)
    yaws = [o.odom.yaw for o in drive(engine, lin, ang, 2.0)]
    turned = float(np.sum(np.angle(np.exp(1j * np.diff(yaws)))))
    assert turned == pytest.approx(ang * 1.9, rel=0.03)


def analytic_ranges(x: float, y: float, yaw: float, half: float, target: tuple[float, float]) -> np.ndarray:
    """Distances from (x, y) to the inner wall faces and the target cylinder, per CONTRACTS.md ray order."""
    out = np.full(360, np.inf)
    for i in range(360):
        a = yaw + math.radians(i)
        c, s = math.cos(a), math.sin(a)
        d = min(((half - x) / c if c > 1e-9 else math.inf), ((-half - x) / c if c < -1e-9 else math.inf),
                ((half - y) / s if s > 1e-9 else math.inf), ((-half - y) / s if s < -1e-9 else math.inf))
        # Ray-circle intersection with the target.
        fx, fy = x - target[0], y - target[1]
        b = fx * c + fy * s
        disc = b * b - (fx * fx + fy * fy - scenarios.TARGET_RADIUS**2)
        if disc >= 0 and -b - math.sqrt(disc) > 0:
            d = min(d, -b - math.sqrt(disc))
        out[i] = d if d <= 3.5 else np.inf
    return out


@pytest.mark.parametrize("pose", [(0.3, -0.2, 0.4), (-1.5, 1.2, -2.0), (1.6, 1.6, math.pi / 2)])
def test_lidar_matches_analytic_walls(engine: MobileEngine, pose: tuple[float, float, float]) -> None:
    target = (0.8, 0.9)
    engine.load(make_layout(pose, target))
    scan = latest(engine).scan
    assert len(scan.ranges) == 360 and scan.angle_min == 0.0
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360)
    assert (scan.range_min, scan.range_max) == (pytest.approx(0.12), pytest.approx(3.5))
    got = np.array(scan.ranges)
    want = analytic_ranges(*pose, 2.0, target)
    # Rays grazing a corner or the cylinder's rim within a degree can go either way: skip those.
    finite = np.isfinite(want) & np.isfinite(got)
    assert np.array_equal(np.isinf(got), np.isinf(want)) or np.mean(np.isinf(got) != np.isinf(want)) < 0.02
    assert finite.sum() > 200
    assert np.max(np.abs(got[finite] - want[finite])) < 0.01


def test_lidar_index_convention_and_range_min(engine: MobileEngine) -> None:
    # Robot faces +y next to the west wall: the wall is on its left (index 90) at 0.3 m.
    engine.load(make_layout((-1.7, 0.0, math.pi / 2), (1.5, 1.5)))
    r = np.array(latest(engine).scan.ranges)
    assert r[90] == pytest.approx(0.3, abs=0.01)
    assert r[270] > 3.0  # right: open arena (3.7 m to the east wall -> inf)
    # An obstacle closer than range_min reads range_min, never hidden.
    box = Shape("obstacle_0", "box", 0.0, 0.0 + 0.17, half_x=0.3, half_y=0.02)
    engine.load(make_layout((0.0, 0.0, 0.0), (1.5, 1.5), [box]))
    r = np.array(latest(engine).scan.ranges)
    assert r[90] == pytest.approx(0.15, abs=0.01)
    box = Shape("obstacle_0", "box", 0.0, 0.0 + 0.11, half_x=0.3, half_y=0.01)
    engine.load(make_layout((0.0, 0.0, 0.0), (1.5, 1.5), [box]))
    assert np.array(latest(engine).scan.ranges)[90] == pytest.approx(0.12)


def white_mask(obs: sim_pb2.Observation) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(obs.frame.jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (240, 320, 3)
    return np.all(img > 225, axis=2)


def project(engine: MobileEngine, point: np.ndarray) -> tuple[float, float]:
    """Pinhole projection of a world point into the front camera (MuJoCo camera looks along -z)."""
    w = engine.world
    pos, mat = w.data.cam_xpos[w.cam_id], w.data.cam_xmat[w.cam_id].reshape(3, 3)
    pc = mat.T @ (point - pos)
    f = 120 / math.tan(math.radians(w.model.cam_fovy[w.cam_id]) / 2)
    return 160 + f * pc[0] / -pc[2], 120 - f * pc[1] / -pc[2]


@pytest.mark.parametrize("target", [(1.2, -0.4), (1.0, 0.3), (1.6, 0.0)])
def test_camera_sees_cylinder_where_geometry_says(engine: MobileEngine, target: tuple[float, float]) -> None:
    engine.load(make_layout((0.0, 0.0, 0.0), target))
    mask = white_mask(latest(engine))
    u, v = project(engine, np.array([*target, 0.2]))
    assert 0 <= u < 320 and 0 <= v < 240
    assert mask[int(v) - 3:int(v) + 4, int(u) - 3:int(u) + 4].all()
    cols = np.nonzero(mask.any(axis=0))[0]
    assert abs((cols.min() + cols.max()) / 2 - u) < 4  # the white blob is centred on the projection
    # Its width matches the cylinder's angular size.
    left = project(engine, np.array([target[0], target[1] + 0.1, 0.2]))[0]
    right = project(engine, np.array([target[0], target[1] - 0.1, 0.2]))[0]
    assert cols.max() - cols.min() + 1 == pytest.approx(right - left, abs=4)


def test_camera_without_cylinder_has_no_white(engine: MobileEngine) -> None:
    engine.load(make_layout((0.0, 0.0, 0.0), (-1.5, 0.5)))  # behind the robot
    assert white_mask(latest(engine)).sum() == 0


def test_collision_detected_and_attributed(engine: MobileEngine) -> None:
    engine.load(make_layout((1.2, 0.0, 0.0), (-1.5, 1.5)))
    drive(engine, 0.26, 0.0, 4.0)
    gt = engine.ground_truth()
    assert [c.__getattribute__("with") for c in gt.collisions][:1] == ["wall_east"]
    assert 1.5 < gt.collisions[0].sim_time < 3.5
    box = Shape("obstacle_0", "box", 0.0, 0.8, half_x=0.2, half_y=0.2)
    engine.load(make_layout((0.0, 0.0, math.pi / 2), (-1.5, -1.5), [box]))
    drive(engine, 0.2, 0.0, 3.0)
    names = {getattr(c, "with") for c in engine.ground_truth().collisions}
    assert names == {"obstacle_0"}


def test_ground_truth_reach_and_rest(engine: MobileEngine) -> None:
    engine.load(make_layout((0.0, 0.0, 0.0), (0.7, 0.0)))
    gt = engine.ground_truth()
    assert gt.distance_to_target == pytest.approx(0.6, abs=0.001) and not gt.within_reach
    drive(engine, 0.1, 0.0, 1.0)
    drive(engine, 0.0, 0.0, 0.5)
    gt = engine.ground_truth()
    assert gt.within_reach and gt.at_rest and gt.reached and gt.reach == pytest.approx(0.55)
    assert gt.path_length == pytest.approx(0.6 - gt.distance_to_target, abs=0.01)


def run_episode(scenario: str, seed: int) -> list[bytes]:
    e = MobileEngine(EngineConfig(clock="lockstep"), scenario, seed)
    rng = np.random.default_rng(7)
    trace = []
    try:
        for _ in range(40):
            e.send_twist(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-2, 2)))
            o = latest(e)
            trace.append(e.world.data.qpos.tobytes() + o.scan.SerializeToString() + o.odom.SerializeToString())
    finally:
        e.stop()
    return trace


def test_lockstep_is_bit_for_bit_reproducible() -> None:
    a, b = run_episode("stage3", 11), run_episode("stage3", 11)
    assert a == b
    assert run_episode("stage3", 12) != a


def test_lockstep_image_less_readers_get_every_observation_and_image_readers_the_latest(engine: MobileEngine) -> None:
    """A slow recorder (no images) of a lockstep sim misses nothing; a camera reader only ever waits for the newest."""
    engine.load(make_layout((0.0, 0.0, 0.0), (1.5, 1.5)))
    slow = engine.broadcaster.subscribe(True)
    fast = engine.broadcaster.subscribe(False)
    slow_cam = engine.broadcaster.subscribe(False)
    assert slow.get(1.0) is not None and fast.get(1.0) is not None  # both start with the latest
    assert slow_cam.get(1.0) is not None
    seqs = []
    for _ in range(20):
        seqs.append(engine.send_twist(0.1, 0.0).seq)
        obs = fast.get(1.0)
        assert obs is not None and obs.seq == seqs[-1] and obs.HasField("frame")
    got = [slow.get(1.0) for _ in seqs]
    assert [o.seq for o in got if o is not None] == seqs and not any(o.HasField("frame") for o in got if o)
    assert slow.get(0.05) is None  # nothing queued behind them
    only = slow_cam.get(1.0)
    assert only is not None and only.seq == seqs[-1] and only.HasField("frame")
    assert slow_cam.get(0.05) is None
    for sub in (slow, fast, slow_cam):
        engine.broadcaster.unsubscribe(sub)


def test_realtime_readers_keep_only_the_latest() -> None:
    from cerebra.sim.broadcast import Broadcaster
    from cerebra.v1 import sim_pb2

    caster = Broadcaster(0)   # the realtime sim's: keep-latest for everyone
    sub = caster.subscribe(True)
    for seq in range(1, 6):
        caster.publish(sim_pb2.Observation(seq=seq))
    only = sub.get(1.0)
    assert only is not None and only.seq == 5 and sub.get(0.05) is None
