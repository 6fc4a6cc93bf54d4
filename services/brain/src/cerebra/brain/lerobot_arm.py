"""The lerobot backend's arm half (LEROBOT_ROBOT=arm): a policy's features checked against the arm's
(`cerebra.common.arm.ARM`) at start-up, the request's named images and state turned into its batch,
and its actions into 7-D arm vectors.

Request images go to `observation.images.<key>` by LEROBOT_CAMERAS (default camera1 <- agentview,
camera2 <- robot0_eye_in_hand, the LeRobot robosuite datasets' names); the state vector goes to
`observation.state` as is. A policy image feature named `empty_camera_<i>` (SmolVLA's `empty_cameras`)
is filled by the policy itself, and SmolVLA's padding of state and action to max_state_dim /
max_action_dim happens in its own processors and model: neither is redone here. A policy's action must
be the arm's, in size and (where the config names them) in names: a 6-D SO-100 policy's joint targets are
not end-effector deltas, so it is refused at start-up, naming both. A shorter action is zero-padded at
the end only where the policy's own config declares a padded size that holds the arm's (SmolVLA's
max_action_dim) and its action names are the arm's first ones; that is logged once.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from cerebra.brain.arm import CameraNeed, vector
from cerebra.brain.policy import ActionVector, ConfigError, ModelOutputError, Observation
from cerebra.common.arm import ARM

log = logging.getLogger("cerebra.brain.lerobot")
IMAGES = "observation.images."
STATE = "observation.state"
EMPTY_CAMERA = "empty_camera_"
PADDED_SIZE = "max_action_dim"   # the policy config's padded action size (SmolVLA)


def parse_cameras(text: str) -> dict[str, str]:
    """LEROBOT_CAMERAS "camera1=agentview,..." -> {policy image key: request camera}; ConfigError naming the bad part."""
    out: dict[str, str] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        key, sep, name = (x.strip() for x in part.partition("="))
        if not sep or not key or name not in ARM.camera_names:
            raise ConfigError(f"LEROBOT_CAMERAS (--lerobot-cameras): {part!r} is not <image key>=<camera>, "
                              f"camera one of {', '.join(ARM.camera_names)}")
        out[key.removeprefix(IMAGES)] = name
    return out


@dataclass(frozen=True)
class ArmFeatures:
    """What the policy takes from an arm request and gives back."""

    cameras: dict[str, CameraNeed]   # policy feature -> the request camera it is fed from (and its size)
    state: bool                      # the policy takes observation.state (9 values)
    action_dim: int                  # the arm's 7, or fewer where the policy declares padding (action_fit)

    @property
    def needs(self) -> list[CameraNeed]:
        return list(self.cameras.values())


def _shape(feature: Any) -> list[int]:
    return [int(v) for v in feature.get("shape", [])] if isinstance(feature, dict) else []


def feature_names(feature: Any) -> list[str] | None:
    """A feature's names, where its config gives them (a list, or LeRobot's {"motors": [...]}); else None."""
    names = feature.get("names") if isinstance(feature, dict) else None
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    if isinstance(names, list) and all(isinstance(n, str) for n in names):
        return names
    return None


def action_fit(cfg: dict[str, Any], where: str) -> int:
    """The policy's action size, checked against the arm's action names; ConfigError naming both.

    Equal sizes pass unless the policy names its actions otherwise. A shorter action passes (to be
    zero-padded at the end) only where the config declares a padded size that holds the arm's action
    (SmolVLA's max_action_dim) and names its actions as the arm's first ones: never a silent reinterpretation.
    """
    feature = (cfg.get("output_features") or {}).get("action")
    action, names = _shape(feature), feature_names(feature)
    robot = ", ".join(ARM.action_names)
    if len(action) != 1:
        raise ConfigError(f"LEROBOT_POLICY_PATH {where}: policy action has shape {action or 'none'}, "
                          f"the arm takes {ARM.action_dim} ({robot})")
    dim = action[0]
    named = f" ({', '.join(names)})" if names else " (unnamed)"
    if dim == ARM.action_dim and (names is None or tuple(names) == ARM.action_names):
        return dim
    padded = cfg.get(PADDED_SIZE)
    if dim < ARM.action_dim and isinstance(padded, int) and padded >= ARM.action_dim and names is not None \
            and tuple(names) == ARM.action_names[:dim]:
        return dim
    why = (f"; a shorter action is padded only where the policy's config declares {PADDED_SIZE} and names "
           f"its actions as the arm's first {dim}") if dim < ARM.action_dim else ""
    raise ConfigError(f"LEROBOT_POLICY_PATH {where}: policy action has {dim} values{named}, the arm takes "
                      f"{ARM.action_dim} ({robot}){why}")


def arm_features(cfg: dict[str, Any], where: str, cameras: dict[str, str]) -> ArmFeatures:
    """Check a policy's features ({"input_features": {key: {"type", "shape"}}, "output_features": ...})
    against the arm; ConfigError naming the mismatch."""
    inputs = cfg.get("input_features") or {}
    action_dim = action_fit(cfg, where)
    needs: dict[str, CameraNeed] = {}
    for key, feature in inputs.items():
        if not (isinstance(feature, dict) and feature.get("type") == "VISUAL"):
            continue
        short = key.removeprefix(IMAGES)
        if short.startswith(EMPTY_CAMERA):
            continue   # the policy fills it (SmolVLA empty_cameras)
        if short not in cameras:
            raise ConfigError(f"LEROBOT_POLICY_PATH {where}: the policy's image {key} has no camera in "
                              f"LEROBOT_CAMERAS ({', '.join(f'{k}={v}' for k, v in cameras.items())})")
        shape = _shape(feature)
        size = (shape[1], shape[2]) if len(shape) == 3 else None
        needs[key] = CameraNeed(cameras[short], size)
    if not needs:
        raise ConfigError(f"LEROBOT_POLICY_PATH {where}: the policy has no image input feature "
                          f"(inputs: {', '.join(inputs) or 'none'})")
    state = inputs.get(STATE)
    if state is not None and _shape(state) != [len(ARM.state_names)]:
        raise ConfigError(f"LEROBOT_POLICY_PATH {where}: policy observation.state has {_shape(state)} values, "
                          f"the arm gives {len(ARM.state_names)} ({', '.join(ARM.state_names)})")
    return ArmFeatures(needs, state is not None, action_dim)


def arm_batch(obs: Observation, feats: ArmFeatures, torch: Any) -> dict[str, Any]:
    """The policy's input batch: each image RGB, CHW, 0..1; the state as is; the instruction as the task."""
    batch: dict[str, Any] = {}
    for key, need in feats.cameras.items():
        rgb = cv2.cvtColor(obs.images_bgr[need.name], cv2.COLOR_BGR2RGB)
        batch[key] = torch.from_numpy(rgb).permute(2, 0, 1).float().div_(255.0).unsqueeze(0)
    if feats.state:
        batch[STATE] = torch.tensor([obs.state or []], dtype=torch.float32)
    batch["task"] = obs.instruction
    batch["robot_type"] = ""
    return batch


class Padder:
    """A policy's actions as 7-D arm vectors (a shorter one, where action_fit let it pass, zero-padded,
    logged once)."""

    def __init__(self, dim: int) -> None:
        self.dim = dim
        self.logged = False

    def vectors(self, steps: list[np.ndarray]) -> list[ActionVector]:
        out = []
        for a in steps:
            a = a[: self.dim]
            if len(a) != self.dim or not np.all(np.isfinite(a)):
                raise ModelOutputError("policy produced a non-finite or short action", str(a.tolist()))
            if self.dim < ARM.action_dim:
                if not self.logged:
                    log.warning("the policy's action has %d values: zero-padded at the end to the arm's %d "
                                "(%s = 0)", self.dim, ARM.action_dim, ", ".join(ARM.action_names[self.dim:]))
                    self.logged = True
                a = np.concatenate([a, np.zeros(ARM.action_dim - self.dim)])
            out.append(ActionVector(vector(a)))
        return out
