"""LeRobot backend: any LeRobot policy (ACT, Diffusion, SmolVLA, ...) with its saved pre/post processors.

The camera image goes to every visual input feature (resized to its shape, RGB,
0..1), `observation.state` is filled from the request's sensor_context by name
(the scan summary's minima, and odometry when a request carries it), the
instruction is the task. Each request computes a fresh chunk with
`predict_action_chunk` (not the policy's internal queue: requests are seconds
apart) and returns its first `n_action_steps` actions, `action_dt_s` apart.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cerebra.brain.policy import Action, ConfigError, Inference, ModelOutputError, Observation, finite
from cerebra.brain.settings import BrainSettings

log = logging.getLogger("cerebra.brain.lerobot")
_HUB_ID = re.compile(r"^[\w.-]+/[\w.-]+$")
RANGE_MAX = 3.5  # a scan minimum with no finite return reads as range_max (as `cerebra record` stores it)
# observation.state layouts by length when LEROBOT_STATE_NAMES is not given (`cerebra record --state`).
DEFAULT_STATE_NAMES = {
    4: ["front_min_m", "left_min_m", "right_min_m", "global_min_m"],
    6: ["odom_v", "odom_omega", "front_min_m", "left_min_m", "right_min_m", "global_min_m"],
}


def check_features(cfg: dict[str, Any], where: str) -> None:
    """The policy must take an image and output a 2-D action (linear_x, angular_z)."""
    inputs = cfg.get("input_features") or {}
    outputs = cfg.get("output_features") or {}
    if not any(isinstance(f, dict) and f.get("type") == "VISUAL" for f in inputs.values()):
        raise ConfigError(f"LEROBOT_POLICY_PATH {where}: the policy has no image input feature "
                          f"(inputs: {', '.join(inputs) or 'none'})")
    action = outputs.get("action")
    shape = list(action.get("shape", [])) if isinstance(action, dict) else []
    if shape != [2]:
        raise ConfigError(f"LEROBOT_POLICY_PATH {where}: the policy's action must be 2-D (linear_x, angular_z), "
                          f"got shape {shape or 'none'}")


class LeRobotPolicy:
    backend = "lerobot"
    decode_width = 0   # full size, then resized to the policy's image shape
    concurrent = False
    stateless = False

    def __init__(self, settings: BrainSettings) -> None:
        path = settings.lerobot_policy_path.strip()
        if not path:
            raise ConfigError("LEROBOT_POLICY_PATH (--lerobot-policy-path) is required for VLA_BACKEND=lerobot")
        local = Path(path).expanduser()
        if local.exists():
            cfg_file = local / "config.json"
            if not local.is_dir() or not cfg_file.is_file():
                raise ConfigError(f"LEROBOT_POLICY_PATH {path!r} is not a saved LeRobot policy (no config.json)")
            try:
                cfg = json.loads(cfg_file.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise ConfigError(f"LEROBOT_POLICY_PATH {path!r}: config.json is unreadable ({err})") from None
            check_features(cfg, repr(path))
            if not (local / "policy_preprocessor.json").is_file():
                raise ConfigError(f"LEROBOT_POLICY_PATH {path!r}: no saved pre/post processors "
                                  "(policy_preprocessor.json); save them next to the policy")
            self.path = str(local)
            self.policy_type = str(cfg.get("type", "?"))
        elif _HUB_ID.match(path) and not path.startswith((".", "/", "~")):
            self.path, self.policy_type = path, "?"  # a hub id: resolved (and checked) when loading
        else:
            raise ConfigError(f"LEROBOT_POLICY_PATH {path!r}: no such folder (and not a hub id like org/name)")
        self.wanted_device = settings.lerobot_device
        self.device = settings.lerobot_device
        self.dt = settings.lerobot_action_dt_s
        self.state_names = [n.strip() for n in settings.lerobot_state_names.split(",") if n.strip()]
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.model = f"lerobot:{self.policy_type}:{Path(path).name}"

    def load(self) -> None:
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        from cerebra.brain.backends._device import pick_device

        self.torch = torch
        self.device = pick_device(self.wanted_device)
        cfg = PreTrainedConfig.from_pretrained(self.path)
        check_features({"input_features": {k: {"type": v.type.name, "shape": list(v.shape)}
                                           for k, v in cfg.input_features.items()},
                        "output_features": {k: {"type": v.type.name, "shape": list(v.shape)}
                                            for k, v in cfg.output_features.items()}}, repr(self.path))
        cfg.device = self.device
        self.cfg = cfg
        self.policy_type = cfg.type
        self.model = f"lerobot:{cfg.type}:{Path(self.path).name}"
        self.policy = get_policy_class(cfg.type).from_pretrained(self.path, config=cfg)
        self.policy.to(self.device).eval()
        self.pre, self.post = make_pre_post_processors(
            cfg, self.path, preprocessor_overrides={"device_processor": {"device": self.device}},
            postprocessor_overrides={"device_processor": {"device": "cpu"}})
        self.image_keys = [k for k, f in cfg.input_features.items() if f.type.name == "VISUAL"]
        self.image_shapes = {k: tuple(cfg.input_features[k].shape) for k in self.image_keys}
        state = cfg.input_features.get("observation.state")
        self.state_dim = int(state.shape[0]) if state is not None else 0
        if self.state_dim:
            names = self.state_names or DEFAULT_STATE_NAMES.get(self.state_dim)
            if not names or len(names) != self.state_dim:
                raise ConfigError(f"LEROBOT_STATE_NAMES: the policy's observation.state has {self.state_dim} values; "
                                  "name them (comma-separated sensor_context keys)")
            self.state_names = names
        self.n_steps = int(getattr(cfg, "n_action_steps", 0) or getattr(cfg, "chunk_size", 1) or 1)
        log.info("lerobot policy %s from %s on %s: images %s, state %s, %d actions per chunk", cfg.type, self.path,
                 self.device, self.image_shapes, self.state_names, self.n_steps)

    def reset(self) -> None:
        if hasattr(self, "policy"):
            self.policy.reset()

    def health(self) -> dict[str, Any]:
        return {"policy_path": self.path, "policy_type": self.policy_type}

    def _state(self, obs: Observation) -> np.ndarray:
        ctx = obs.sensor_context or {}
        scan = obs.scan or {}
        odom = ctx.get("odom") if isinstance(ctx.get("odom"), dict) else {}
        values = []
        for name in self.state_names:
            if name.startswith("odom_"):
                v = finite(odom.get(name[5:], ctx.get(name)))
                values.append(0.0 if v is None else v)
            else:
                v = finite(scan.get(name, ctx.get(name)))
                values.append(RANGE_MAX if v is None else min(v, RANGE_MAX))
        return np.asarray(values, np.float32)

    def infer(self, obs: Observation) -> Inference:
        torch = self.torch
        assert obs.image_bgr is not None
        rgb = cv2.cvtColor(obs.image_bgr, cv2.COLOR_BGR2RGB)
        batch: dict[str, Any] = {}
        for key in self.image_keys:
            c, h, w = self.image_shapes[key]
            img = rgb if rgb.shape[:2] == (h, w) else cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
            batch[key] = torch.from_numpy(img).permute(2, 0, 1).float().div_(255.0).unsqueeze(0)
        if self.state_dim:
            batch["observation.state"] = torch.from_numpy(self._state(obs)).unsqueeze(0)
        batch["task"] = obs.instruction
        batch["robot_type"] = ""
        with torch.inference_mode():
            chunk = self.policy.predict_action_chunk(self.pre(batch))
            if chunk.ndim == 2:
                chunk = chunk.unsqueeze(1)
            chunk = chunk[:, : self.n_steps]
            steps = [self.post(chunk[:, i]).reshape(-1).cpu().numpy() for i in range(chunk.shape[1])]
        actions = []
        for a in steps:
            if not np.all(np.isfinite(a[:2])):
                raise ModelOutputError("policy produced a non-finite action", str(a.tolist()))
            actions.append(Action(float(a[0]), float(a[1])).clamped(self.max_lin, self.max_ang))
        return Inference(actions, raw=f"{self.policy_type} chunk of {len(actions)}", action_dt_s=self.dt)
