"""LeRobot backend: any LeRobot policy (ACT, Diffusion, SmolVLA, ...) with its saved pre/post processors.

The camera image goes to every visual input feature (resized to its shape, RGB,
0..1), `observation.state` is filled from the request's sensor_context by name
(the scan summary's minima, and odometry when a request carries it), the
instruction is the task. A state value that is missing or not a finite number is a
422 naming the key, unless LEROBOT_STATE_DEFAULTS gives that key a default: then the
default is used, counted and named in the answer (`state_defaults`). Each request
computes a fresh chunk with `predict_action_chunk` (not the policy's internal queue:
requests are seconds apart) and returns its first `n_action_steps` actions,
`action_dt_s` apart.

When the checkpoint folder holds lerobot-train's train_config.json and its dataset
was recorded by `cerebra record` (meta/info.json "cerebra" key), the scan sector
widths recorded there must match LEROBOT_SCAN_FRONT_DEG / LEROBOT_SCAN_SIDE_DEG (else
the policy would be served minima of other sectors than it was trained on), and its
state names are used when LEROBOT_STATE_NAMES is unset.
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cerebra.brain.arm import CameraNeed
from cerebra.brain.lerobot_arm import ArmFeatures, Padder, arm_batch, arm_features, parse_cameras
from cerebra.brain.policy import Action, BrainError, ConfigError, Inference, ModelOutputError, Observation, finite
from cerebra.brain.settings import BrainSettings
from cerebra.common.arm import ARM
from cerebra.common.robot import MOBILE_BASE

log = logging.getLogger("cerebra.brain.lerobot")
_HUB_ID = re.compile(r"^[\w.-]+/[\w.-]+$")
# observation.state layouts by length when neither LEROBOT_STATE_NAMES nor the dataset names them
# (`cerebra record --state`).
DEFAULT_STATE_NAMES = {
    4: ["front_min_m", "left_min_m", "right_min_m", "global_min_m"],
    6: ["odom_v", "odom_omega", "front_min_m", "left_min_m", "right_min_m", "global_min_m"],
}


class StateError(BrainError):
    """sensor_context cannot give the policy the state it was trained on."""

    status = 422


def parse_defaults(text: str) -> dict[str, float]:
    """LEROBOT_STATE_DEFAULTS "key=value,key=value" -> {key: value}; ConfigError naming the bad part."""
    out: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        key, sep, value = (x.strip() for x in part.partition("="))
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not key or not math.isfinite(number):
            raise ConfigError(f"LEROBOT_STATE_DEFAULTS (--lerobot-state-defaults): {part!r} is not key=number")
        out[key] = number
    return out


@dataclass(frozen=True)
class Recorded:
    """What `cerebra record` stamped into the training dataset's meta/info.json."""

    where: str
    front_deg: float | None = None
    side_deg: float | None = None
    state_names: list[str] = field(default_factory=list)


def recorded_info(checkpoint: Path) -> Recorded | None:
    """The "cerebra" key of the dataset that train_config.json's dataset.root names, if there is one."""
    try:
        train = json.loads((checkpoint / "train_config.json").read_text())
        root = Path(str(train["dataset"]["root"])).expanduser()
        info = json.loads((root / "meta" / "info.json").read_text())["cerebra"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(info, dict):
        return None

    def number(key: str) -> float | None:
        v = info.get(key)
        return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None

    names = info.get("state_names")
    return Recorded(str(root), number("scan_front_deg"), number("scan_side_deg"),
                    [str(n) for n in names] if isinstance(names, list) else [])


def check_widths(rec: Recorded, front_deg: float, side_deg: float) -> None:
    """Refuse a policy trained on scan minima of other sector widths than this brain will be sent."""
    for what, have, want, env in (("scan_front_deg", rec.front_deg, front_deg, "LEROBOT_SCAN_FRONT_DEG"),
                                  ("scan_side_deg", rec.side_deg, side_deg, "LEROBOT_SCAN_SIDE_DEG")):
        if have is not None and not math.isclose(have, want, abs_tol=1e-6):
            raise ConfigError(f"{env} = {want:g} deg, but the policy's training dataset ({rec.where}) was "
                              f"recorded with {what} = {have:g} deg; set {env}={have:g} (and the cerebellum's "
                              "scan sectors to match) or serve a policy trained on these sectors")


def _section(ctx: dict[str, Any], key: str) -> dict[str, Any]:
    value = ctx.get(key)
    return value if isinstance(value, dict) else {}


# What a state value can physically be (beyond: a 422 naming the key): four times the base's limits for
# odometry, a distance between 0 and MAX_SCAN_M for the scan minima (clipped to range_max when used).
MAX_SCAN_M = 100.0


def state_bounds(name: str) -> tuple[float, float]:
    """The physically possible range of an observation.state value of the mobile base."""
    if name == "odom_v":
        return -4 * MOBILE_BASE.max_lin, 4 * MOBILE_BASE.max_lin
    if name == "odom_omega":
        return -4 * MOBILE_BASE.max_ang, 4 * MOBILE_BASE.max_ang
    if name.startswith("odom_"):
        return -math.inf, math.inf
    return 0.0, MAX_SCAN_M


class StateReader:
    """observation.state from sensor_context, by name: `odom_<x>` from sensor_context.odom.<x>, the
    rest from sensor_context.scan (either also directly from sensor_context)."""

    def __init__(self, names: list[str], defaults: dict[str, float], front_deg: float, side_deg: float) -> None:
        unknown = sorted(set(defaults) - set(names))
        if unknown:
            raise ConfigError(f"LEROBOT_STATE_DEFAULTS names {', '.join(unknown)}, not in the policy's "
                              f"observation.state ({', '.join(names)})")
        self.names, self.defaults = names, defaults
        self.widths = {"front_deg": front_deg, "side_deg": side_deg}

    def read(self, ctx: dict[str, Any] | None) -> tuple[np.ndarray, list[str]]:
        """(state vector, keys filled from defaults); StateError naming the first unusable key."""
        ctx = ctx if isinstance(ctx, dict) else {}
        scan, odom = _section(ctx, "scan"), _section(ctx, "odom")
        self._check_widths(scan)
        values: list[float] = []
        used: list[str] = []
        for name in self.names:
            odometry = name.startswith("odom_")
            where = f"sensor_context.odom.{name[5:]}" if odometry else f"sensor_context.scan.{name}"
            raw = odom.get(name[5:], ctx.get(name)) if odometry else scan.get(name, ctx.get(name))
            v = finite(raw)
            if v is None:
                if name not in self.defaults:
                    what = "missing" if raw is None else f"not a finite number ({raw!r})"
                    if not odometry and scan.get("reason"):
                        what += f" (scan: {scan['reason']})"
                    raise StateError(f"observation.state key {name!r} ({where}) is {what}; the policy needs it "
                                     "(LEROBOT_STATE_DEFAULTS can name a default for a brain asked without it)")
                v = self.defaults[name]
                used.append(name)
            lo, hi = state_bounds(name)
            if not lo <= v <= hi:
                raise StateError(f"observation.state key {name!r} ({where}) = {raw!r} is impossible for the "
                                 f"mobile base: outside [{lo:g}, {hi:g}]")
            values.append(v if odometry else min(v, MOBILE_BASE.range_max))
        return np.asarray(values, np.float32), used

    def _check_widths(self, scan: dict[str, Any]) -> None:
        for key, want in self.widths.items():
            if key in scan:
                have = finite(scan[key])
                if have is None or not math.isclose(have, want, abs_tol=1e-6):
                    raise StateError(f"sensor_context.scan.{key} = {scan[key]!r}, but the policy expects scan "
                                     f"minima over +-{want:g} deg (LEROBOT_SCAN_{key[:-4].upper()}_DEG)")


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
        arm = " (an arm policy? LEROBOT_ROBOT=arm)" if shape == [ARM.action_dim] else ""
        raise ConfigError(f"LEROBOT_POLICY_PATH {where}: the policy's action must be 2-D (linear_x, angular_z): "
                          f"policy action has shape {shape or 'none'}, the mobile base takes 2{arm}")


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
        self.robot = settings.lerobot_robot
        self.robots = (self.robot,)
        self.cameras = parse_cameras(settings.lerobot_cameras)
        self.arm: ArmFeatures | None = None
        self.camera_needs: list[CameraNeed] = []
        if local.exists():
            cfg_file = local / "config.json"
            if not local.is_dir() or not cfg_file.is_file():
                raise ConfigError(f"LEROBOT_POLICY_PATH {path!r} is not a saved LeRobot policy (no config.json)")
            try:
                cfg = json.loads(cfg_file.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise ConfigError(f"LEROBOT_POLICY_PATH {path!r}: config.json is unreadable ({err})") from None
            self._check(cfg, repr(path))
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
        self.device: str = settings.lerobot_device
        self.dt = settings.lerobot_action_dt_s
        if self.robot == ARM.kind and "lerobot_action_dt_s" not in settings.model_fields_set:
            self.dt = ARM.control_period_s
        self.state_names = [n.strip() for n in settings.lerobot_state_names.split(",") if n.strip()]
        self.state_defaults = parse_defaults(settings.lerobot_state_defaults)
        self.widths = (settings.lerobot_scan_front_deg, settings.lerobot_scan_side_deg)
        rec = recorded_info(local) if local.is_dir() else None
        if rec is not None:
            check_widths(rec, *self.widths)
            if not self.state_names and rec.state_names:
                self.state_names = rec.state_names
                log.info("observation.state names from the training dataset %s: %s", rec.where, rec.state_names)
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.model = f"lerobot:{self.policy_type}:{Path(path).name}"
        self.reader: StateReader | None = None

    def _check(self, cfg: dict[str, Any], where: str) -> ArmFeatures | None:
        """The policy's features against LEROBOT_ROBOT's; ConfigError naming the mismatch."""
        if self.robot == ARM.kind:
            return arm_features(cfg, where, self.cameras)
        check_features(cfg, where)
        return None

    def load(self) -> None:
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        from cerebra.brain.backends._device import pick_device

        self.torch = torch
        self.device = pick_device(self.wanted_device)
        cfg = PreTrainedConfig.from_pretrained(self.path)
        self.arm = self._check({"input_features": {k: {"type": v.type.name, "shape": list(v.shape)}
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
        self.n_steps = int(getattr(cfg, "n_action_steps", 0) or getattr(cfg, "chunk_size", 1) or 1)
        if self.arm is not None:
            self.camera_needs, self.padder = self.arm.needs, Padder(self.arm.action_dim)
            self.state_names = list(ARM.state_names) if self.arm.state else []
            log.info("lerobot arm policy %s from %s on %s: images %s, %d actions per chunk", cfg.type, self.path,
                     self.device, {k: n.name for k, n in self.arm.cameras.items()}, self.n_steps)
            return
        if self.state_dim:
            names = self.state_names or DEFAULT_STATE_NAMES.get(self.state_dim)
            if not names or len(names) != self.state_dim:
                raise ConfigError(f"LEROBOT_STATE_NAMES: the policy's observation.state has {self.state_dim} values; "
                                  "name them (comma-separated sensor_context keys)")
            self.state_names = names
            self.reader = StateReader(names, self.state_defaults, *self.widths)
        log.info("lerobot policy %s from %s on %s: images %s, state %s, %d actions per chunk", cfg.type, self.path,
                 self.device, self.image_shapes, self.state_names, self.n_steps)

    def reset(self) -> None:
        if hasattr(self, "policy"):
            self.policy.reset()

    def health(self) -> dict[str, Any]:
        return {"policy_path": self.path, "policy_type": self.policy_type, "robot": self.robot,
                "cameras": {k: n.name for k, n in self.arm.cameras.items()} if self.arm else None,
                "state_names": self.state_names,
                "state_defaults": self.state_defaults}

    @property
    def state_default_keys(self) -> list[str]:
        """Keys LEROBOT_STATE_DEFAULTS may fill (their counters start at 0)."""
        return sorted(self.state_defaults)

    def _chunk(self, batch: dict[str, Any]) -> list[np.ndarray]:
        """The policy's next chunk (its first n_action_steps), post-processed, one array per step."""
        with self.torch.inference_mode():
            chunk = self.policy.predict_action_chunk(self.pre(batch))
            if chunk.ndim == 2:
                chunk = chunk.unsqueeze(1)
            chunk = chunk[:, : self.n_steps]
            return [self.post(chunk[:, i]).reshape(-1).cpu().numpy() for i in range(chunk.shape[1])]

    def infer(self, obs: Observation) -> Inference:
        if self.arm is not None:
            vectors = self.padder.vectors(self._chunk(arm_batch(obs, self.arm, self.torch)))
            return Inference([], raw=f"{self.policy_type} chunk of {len(vectors)}", action_dt_s=self.dt,
                             vectors=vectors)
        torch = self.torch
        assert obs.image_bgr is not None
        rgb = cv2.cvtColor(obs.image_bgr, cv2.COLOR_BGR2RGB)
        batch: dict[str, Any] = {}
        for key in self.image_keys:
            c, h, w = self.image_shapes[key]
            img = rgb if rgb.shape[:2] == (h, w) else cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
            batch[key] = torch.from_numpy(img).permute(2, 0, 1).float().div_(255.0).unsqueeze(0)
        used: list[str] = []
        if self.reader is not None:
            state, used = self.reader.read(obs.sensor_context)
            batch["observation.state"] = torch.from_numpy(state).unsqueeze(0)
        batch["task"] = obs.instruction
        batch["robot_type"] = ""
        steps = self._chunk(batch)
        actions = []
        for a in steps:
            if not np.all(np.isfinite(a[:2])):
                raise ModelOutputError("policy produced a non-finite action", str(a.tolist()))
            actions.append(Action(float(a[0]), float(a[1])).clamped(self.max_lin, self.max_ang))
        return Inference(actions, raw=f"{self.policy_type} chunk of {len(actions)}", action_dt_s=self.dt,
                         extra={"state_defaults": used} if used else {})
