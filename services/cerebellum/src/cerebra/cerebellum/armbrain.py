"""The arm's `POST /act`: the request body (named camera frames and the state) and the answer check
(action vectors of the spec's dimension, finite). Shapes: docs/CONTRACTS.md, "Brain: the arm's /act"."""

from __future__ import annotations

import math
from functools import partial

from .actions import Vec
from .armlink import ArmRecord
from .brain import BadResponseError, ChunkLimits, Parser, action_dt, chunk_rows
from .coordinator import b64
from .robotspec import RobotSpec


class ArmRequests:
    """The /act body for an arm observation: the spec's cameras that are in it, and the state."""

    skips_frames_for_blind_brains = True

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec

    def body(self, rec: ArmRecord, instruction: str, obs_age: float,
             images_ignored: bool = False) -> tuple[dict[str, object] | None, float]:
        """`images_ignored`: the brain said its answers never depend on the pixels, so the latest frames
        the loop has go with the fresh state and the request is as old as the observation."""
        frame_age = obs_age + max(0.0, rec.sim_time - rec.frame_stamp) if rec.frame_stamp and not images_ignored \
            else obs_age
        images = {name: b64(rec.frames[name]) for name in self.spec.camera_names if name in rec.frames}
        if not images or not rec.state:
            return None, frame_age
        return {"instruction": instruction, "images": images, "state": list(rec.state),
                "state_names": list(rec.state_names)}, frame_age


def vector(obj: object, dim: int) -> Vec:
    """One `{"values": [...]}` action of `dim` finite numbers."""
    values = obj.get("values") if isinstance(obj, dict) else None
    if not isinstance(values, list):
        raise BadResponseError("action is not an object with a values list")
    if len(values) != dim:
        raise BadResponseError(f"action has {len(values)} values, the robot takes {dim}")
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in values):
        raise BadResponseError("action values are not numbers")
    if not all(math.isfinite(v) for v in values):
        raise BadResponseError("action values are not finite")
    return Vec(tuple(float(v) for v in values))


def parse_vector_response(body: object, limits: ChunkLimits, dim: int) -> tuple[Vec, list[Vec], float | None, str]:
    """Validate a 200 arm answer: (action, chunk, action_dt_s, model)."""
    if not isinstance(body, dict):
        raise BadResponseError("body is not a JSON object")
    action = vector(body.get("action"), dim)
    chunk = [vector(a, dim) for a in chunk_rows(body, limits)]
    model = body.get("model")
    return action, chunk, action_dt(body, limits), model if isinstance(model, str) else ""


def vector_parser(dim: int) -> Parser[Vec]:
    return partial(parse_vector_response, dim=dim)
