"""Pure mapping between a LeRobot robot's feature dicts and the Sim contract (RobotSpec, Observation).

LeRobot describes a robot by flat dicts: a float feature is one proprioceptive value (a joint's
position, the eef's x), a `(H, W, 3)` tuple is an RGB camera. Here floats become `state_names`
(observation) and the action vector (action), 3-channel images become named cameras; other features
(depth maps `(H, W, 1)`, anything else) are not served and are listed by `FeatureMap.ignored`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cerebra.sim.jpeg import encode_jpeg
from cerebra.v1 import sim_pb2

KIND = "arm"  # RobotSpec.kind of every robot the bridge serves
# Where a motors-bus robot (SO-100/101, Koch, OMX...) normalises each joint, by MotorNormMode value:
# degrees about the calibrated middle (half-turn homing puts that mid-range, so within +-180), or the
# calibrated range mapped onto [-100, 100] / [0, 100] (the gripper). The bus also clamps goals to it.
NORM_MODE_BOUNDS: dict[str, tuple[float, float]] = {
    "degrees": (-180.0, 180.0),
    "range_m100_100": (-100.0, 100.0),
    "range_0_100": (0.0, 100.0),
}


@dataclass(frozen=True)
class Camera:
    name: str
    height: int
    width: int


@dataclass(frozen=True)
class FeatureMap:
    """A robot's features sorted into what the Sim contract carries."""

    state_names: tuple[str, ...]
    cameras: tuple[Camera, ...]
    action_names: tuple[str, ...]
    ignored: tuple[str, ...]  # observation features not served (depth, non-RGB, unknown types)


def _is_scalar(kind: Any) -> bool:
    return kind in (float, int, bool)


def _is_rgb(kind: Any) -> bool:
    return isinstance(kind, tuple) and len(kind) == 3 and kind[2] == 3


def map_features(observation: Mapping[str, Any], action: Mapping[str, Any]) -> FeatureMap:
    """Sort the features; ValueError for an action feature that is not one float."""
    bad = [k for k, v in action.items() if not _is_scalar(v)]
    if bad:
        raise ValueError(f"action features must each be one float; not {', '.join(bad)}")
    state = tuple(k for k, v in observation.items() if _is_scalar(v))
    cams = tuple(Camera(k, int(v[0]), int(v[1])) for k, v in observation.items() if _is_rgb(v))
    ignored = tuple(k for k, v in observation.items() if not _is_scalar(v) and not _is_rgb(v))
    return FeatureMap(state, cams, tuple(action), ignored)


def bus_bounds(robot: Any, action_names: Sequence[str]) -> tuple[list[float], list[float]] | None:
    """Bounds of a motors-bus robot's `<motor>.pos` actions from each motor's norm mode, else None."""
    motors = getattr(getattr(robot, "bus", None), "motors", None)
    if not isinstance(motors, Mapping):
        return None
    low, high = [], []
    for name in action_names:
        motor = motors.get(name.removesuffix(".pos"))
        mode = getattr(getattr(motor, "norm_mode", None), "value", None)
        if not name.endswith(".pos") or mode not in NORM_MODE_BOUNDS:
            return None
        lo, hi = NORM_MODE_BOUNDS[mode]
        low.append(lo)
        high.append(hi)
    return low, high


def action_bounds(robot: Any, action_names: Sequence[str]) -> tuple[list[float], list[float]]:
    """The robot's own `action_bounds()` (cerebra_sim_arm: [-1, 1]), else a motors bus's norm ranges,
    else unbounded (+-inf: the bridge then checks only length and finiteness)."""
    own = getattr(robot, "action_bounds", None)
    if callable(own):
        low, high = own()
        return [float(v) for v in low], [float(v) for v in high]
    found = bus_bounds(robot, action_names)
    if found is not None:
        return found
    return [-math.inf] * len(action_names), [math.inf] * len(action_names)


def robot_spec(name: str, features: FeatureMap, low: Sequence[float], high: Sequence[float],
               control_period_s: float, scenarios: Sequence[str]) -> sim_pb2.RobotSpec:
    action = sim_pb2.ActionSpec(dim=len(features.action_names), names=list(features.action_names),
                                low=list(low), high=list(high), control_period_s=control_period_s)
    cameras = [sim_pb2.CameraSpec(name=c.name, width=c.width, height=c.height) for c in features.cameras]
    return sim_pb2.RobotSpec(kind=KIND, name=name, action=action, state_names=list(features.state_names),
                             cameras=cameras, scenarios=list(scenarios))


@dataclass(frozen=True)
class Stamp:
    """Where an observation sits: its time since the episode started, its episode, its seq."""

    sim_time: float
    episode_id: str
    seq: int


def observation(obs: Mapping[str, Any], features: FeatureMap, stamp: Stamp, jpeg_quality: int,
                table_contacts: Sequence[str] = ()) -> sim_pb2.Observation:
    """One `get_observation()` dict as a Sim Observation: named state, one upright JPEG per camera."""
    frames = []
    for cam in features.cameras:
        img = np.ascontiguousarray(obs[cam.name], dtype=np.uint8)
        frames.append(sim_pb2.CameraFrame(jpeg=encode_jpeg(img, jpeg_quality), width=img.shape[1],
                                          height=img.shape[0], stamp=stamp.sim_time, name=cam.name))
    state = sim_pb2.StateVector(names=list(features.state_names),
                                values=[float(obs[n]) for n in features.state_names])
    return sim_pb2.Observation(sim_time=stamp.sim_time, seq=stamp.seq, episode_id=stamp.episode_id,
                               frames=frames, state=state, table_contacts=list(table_contacts))
