"""Protobuf messages -> plain JSON for HTTP clients (no inf/NaN: JSON has none, they become null)."""

from __future__ import annotations

import json
import math
from typing import Any

from cerebra.common.sources import source_name
from cerebra.v1 import cerebellum_pb2, sim_pb2


def finite(x: float, ndigits: int = 4) -> float | None:
    """A rounded finite number, or None for inf/NaN (e.g. no lidar hit within range)."""
    return round(x, ndigits) if math.isfinite(x) else None


# The brain's debug object is passed through only up to this size (JSON text), as the cerebellum keeps it.
MAX_DEBUG_BYTES = 64 * 1024


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def debug_object(text: str, limit: int = MAX_DEBUG_BYTES) -> dict[str, Any] | None:
    """The brain's debug JSON text as an object; None when empty, over `limit` bytes, not plain JSON
    (NaN, Infinity) or not an object."""
    if not text or len(text.encode()) > limit:
        return None
    try:
        value = json.loads(text, parse_constant=_no_constant)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def brain_debug_to_dict(robot: str, d: cerebellum_pb2.BrainDebug) -> dict[str, Any]:
    return {"debug": debug_object(d.json), "episode_id": d.episode_id, "sim_time": finite(d.sim_time, 3) or 0.0,
            "robot": robot}


LIDAR_FIELDS = ("front_min_m", "left_min_m", "right_min_m", "global_min_m")


def lidar_min(m: cerebellum_pb2.LidarMinima, field: str) -> float | None:
    """One lidar minimum in metres; None when the cerebellum left it unset (no reading in that sector)."""
    return finite(getattr(m, field), 3) if m.HasField(field) else None


def state_to_dict(v: sim_pb2.StateVector) -> dict[str, Any] | None:
    """A named state vector (the arm's proprioception) as {names, values}; None when empty (the mobile base)."""
    if not v.names and not v.values:
        return None
    return {"names": list(v.names), "values": [finite(x, 5) for x in v.values]}


TASK_STATE_NAMES = {cerebellum_pb2.TASK_ACCEPTED: "accepted", cerebellum_pb2.TASK_RUNNING: "running",
                    cerebellum_pb2.TASK_SUCCEEDED: "succeeded", cerebellum_pb2.TASK_FAILED: "failed",
                    cerebellum_pb2.TASK_CANCELLED: "cancelled", cerebellum_pb2.TASK_INTERRUPTED: "interrupted"}
ACTIVE_STATES = ("accepted", "running")


def task_to_dict(robot: str, t: cerebellum_pb2.Task) -> dict[str, Any]:
    state = TASK_STATE_NAMES.get(t.state, "unknown")
    f = t.feedback
    return {"id": t.id, "text": t.text, "state": state, "active": state in ACTIVE_STATES,
            "reason": t.reason or None, "done_by": t.done_by or None,
            "accepted_at": finite(t.accepted_at, 3) or None, "started_at": finite(t.started_at, 3) or None,
            "ended_at": finite(t.ended_at, 3) or None, "elapsed_s": finite(t.elapsed_s, 2) or 0.0,
            "time_limit_s": finite(t.time_limit_s, 2) or None,
            "feedback": {"source": source_name(f.source) or "unknown", "distance_m": finite(f.distance_m, 3) or 0.0,
                         "brain_progress": f.brain_progress or None, "ticks": f.ticks},
            "robot": robot}


def status_to_dict(robot: str, s: cerebellum_pb2.Status) -> dict[str, Any]:
    return {
        "robot": robot,
        "instruction": s.instruction or None,
        "instruction_id": s.instruction_id or None,
        "instruction_set_at": s.instruction_set_at or None,
        "last_twist": {"linear_x": finite(s.last_twist.linear_x), "angular_z": finite(s.last_twist.angular_z)},
        "source": source_name(s.source) or "unknown",
        "brain_latency_ms": finite(s.brain_latency_ms, 1) if s.brain_latency_ms > 0 else None,
        "brain_action_age_s": finite(s.brain_action_age_s, 3) if s.brain_action_age_s >= 0 else None,
        "brain_model": s.brain_model or None,
        "last_brain_error": s.last_brain_error or None,
        "brain_requests": s.brain_requests,
        "brain_failures": s.brain_failures,
        "queued_actions": s.queued_actions,
        "brain_outcomes": {k: s.brain_outcomes[k] for k in sorted(s.brain_outcomes)},
        "lidar": {**{f: lidar_min(s.lidar, f) for f in LIDAR_FIELDS}, "obstacle_front": s.lidar.obstacle_front},
        "loop": {
            "control_hz": finite(s.loop.control_hz, 2),
            "last_period_ms": finite(s.loop.last_period_ms, 2),
            "last_compute_ms": finite(s.loop.last_compute_ms, 3),
            "overruns": s.loop.overruns,
            "ticks": s.loop.ticks,
        },
        "sim_connected": s.sim_connected,
        "observation_age_s": finite(s.observation_age_s, 3) if s.observation_age_s >= 0 else None,
        "episode_id": s.episode_id or None,
        "sim_time": finite(s.sim_time, 3),
        "lockstep": s.lockstep,
        # the robot the loop drives, and the arm's view of it (null / empty for the mobile base)
        "robot_kind": s.robot_kind or None,
        "last_action": [finite(v) for v in s.last_action] if s.last_action else None,
        "interventions": {k: s.interventions[k] for k in sorted(s.interventions)},
        "state": state_to_dict(s.state),
        # the current task (the latest, ended or not; null before the first instruction)
        "task": task_to_dict(robot, s.task) if s.HasField("task") else None,
    }


def observation_to_dict(robot: str, obs: sim_pb2.Observation) -> dict[str, Any]:
    """Scan + odometry of one observation (the camera goes out as JPEG, not JSON)."""
    scan = obs.scan
    return {
        "robot": robot,
        "sim_time": finite(obs.sim_time, 3),
        "seq": obs.seq,
        "episode_id": obs.episode_id,
        "scan": {
            "angle_min": finite(scan.angle_min, 6),
            "angle_increment": finite(scan.angle_increment, 6),
            "range_min": finite(scan.range_min, 3),
            "range_max": finite(scan.range_max, 3),
            "ranges": [finite(r, 3) for r in scan.ranges],
        },
        "odom": {"x": finite(obs.odom.x), "y": finite(obs.odom.y), "yaw": finite(obs.odom.yaw),
                 "v": finite(obs.odom.v), "omega": finite(obs.odom.omega)},
        "frame": {"width": obs.frame.width, "height": obs.frame.height, "has_image": bool(obs.frame.jpeg)},
        "frames": [{"name": f.name, "width": f.width, "height": f.height, "has_image": bool(f.jpeg)}
                   for f in obs.frames],
        "state": state_to_dict(obs.state),
        "table_contacts": list(obs.table_contacts),
    }


def robot_spec_to_dict(robot: str, spec: sim_pb2.RobotSpec) -> dict[str, Any]:
    """The sim's RobotSpec: which robot, its action and state names, its cameras and scenarios."""
    a = spec.action
    return {"robot": robot, "kind": spec.kind, "name": spec.name,
            "action": {"dim": a.dim, "names": list(a.names), "low": [finite(x) for x in a.low],
                       "high": [finite(x) for x in a.high], "control_period_s": finite(a.control_period_s)},
            "state_names": list(spec.state_names),
            "cameras": [{"name": c.name, "width": c.width, "height": c.height} for c in spec.cameras],
            "scenarios": list(spec.scenarios)}
