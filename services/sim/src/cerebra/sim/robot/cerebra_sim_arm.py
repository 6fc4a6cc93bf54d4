"""`CerebraSimArm`: the robosuite Panda arm sim (cerebra.sim.arm.env) behind LeRobot's `Robot` interface.

Features are LeRobot's flat dicts: the 9 state values by `ARM.state_names` (float each) and one upright
H x W x 3 uint8 image per `ARM.camera_names`; the action is `ARM.action_names` (float each, OSC_POSE
deltas in [-1, 1]). Each `send_action` is one 50 ms control step (a delta action is one step's motion),
so between actions the simulated world stands still and the arm holds its pose, as a real arm holds its
last goal. Every robosuite call runs on one worker thread (it owns the EGL context).

Beyond LeRobot's interface it offers what only a simulator has, used by `cerebra-robot-bridge` when
present: `reset_episode`, `ground_truth`, `table_contacts` (see `cerebra.sim.robot.link.SimulatedRobot`).
"""

from __future__ import annotations

import logging
from concurrent.futures import ThreadPoolExecutor
from functools import cached_property
from typing import Any

import numpy as np
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from cerebra.common.arm import ARM
from cerebra.sim.actions import clip_action
from cerebra.sim.arm import messages
from cerebra.sim.arm.env import ArmEnv, StepOut
from cerebra.sim.robot.config_cerebra_sim_arm import CerebraSimArmConfig
from cerebra.v1 import sim_pb2

log = logging.getLogger("cerebra.sim.robot")


def action_values(action: dict[str, Any], names: tuple[str, ...]) -> list[float]:
    """The action dict as a vector in `names` order; ValueError naming any missing or unknown key."""
    missing = [n for n in names if n not in action]
    unknown = sorted(set(action) - set(names))
    if missing or unknown:
        raise ValueError(f"action keys must be {', '.join(names)}; missing {missing}, unknown {unknown}")
    return [float(action[n]) for n in names]


class CerebraSimArm(Robot):
    config_class = CerebraSimArmConfig
    name = "cerebra_sim_arm"
    scenarios = ARM.scenarios
    control_period_s = ARM.control_period_s
    time_limit_s = ARM.time_limit_s

    def __init__(self, config: CerebraSimArmConfig) -> None:
        super().__init__(config)
        self.config = config
        self.scenario, self.seed = config.scenario, config.seed
        self._pool: ThreadPoolExecutor | None = None
        self._envs: dict[str, ArmEnv] = {}
        self._last: StepOut | None = None

    # --- features (valid whether connected or not) ------------------------------------------
    @cached_property
    def observation_features(self) -> dict[str, type | tuple[int, ...]]:
        cams = {c: (self.config.camera_height, self.config.camera_width, 3) for c in ARM.camera_names}
        return {**dict.fromkeys(ARM.state_names, float), **cams}

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(ARM.action_names, float)

    def action_bounds(self) -> tuple[list[float], list[float]]:
        return list(ARM.action_low), list(ARM.action_high)

    # --- lifecycle -----------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self._pool is not None

    def connect(self, calibrate: bool = True) -> None:
        """Build the robosuite task (seconds) and start its first episode. Nothing to calibrate."""
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected.")
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="sim-robot-arm")
        try:
            self._run(self._reset, self.scenario, self.seed)
        except BaseException:
            self._shutdown()
            raise
        log.info("%s connected: %s, seed %d", self.name, self.scenario, self.seed)

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """A simulated arm needs no calibration."""

    def configure(self) -> None:
        """Nothing to configure: the controller (OSC_POSE, 20 Hz) is fixed by `cerebra.common.arm.ARM`."""

    def disconnect(self) -> None:
        self._require_connected()
        self._shutdown()
        log.info("%s disconnected", self.name)

    def _shutdown(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.submit(self._close_envs).result()
            pool.shutdown(wait=True)

    def _close_envs(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()
        self._last = None

    # --- LeRobot's I/O -------------------------------------------------------------------------
    def get_observation(self) -> dict[str, Any]:
        """The state after the latest step (or reset): floats by state name, upright RGB images by camera."""
        self._require_connected()
        out = self._last
        assert out is not None
        return {**{n: float(v) for n, v in zip(ARM.state_names, out.state, strict=True)}, **out.images}

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        """One control step with the action clipped to [-1, 1]; returns the action actually applied.
        ValueError for missing/unknown keys, and (cerebra.sim.actions.ActionError) for NaN/inf."""
        self._require_connected()
        applied, _ = clip_action(action_values(action, ARM.action_names), ARM.action_low, ARM.action_high)
        self._run(self._step, np.asarray(applied))
        return dict(zip(ARM.action_names, applied, strict=True))

    # --- what only a simulator has (the bridge uses these when present) -----------------------
    def reset_episode(self, scenario: str, seed: int) -> None:
        """A new episode ("" keeps the scenario); ValueError for an unknown scenario."""
        self._require_connected()
        scenario = scenario or self.scenario
        if scenario not in ARM.scenarios:
            raise ValueError(f"unknown scenario {scenario!r}; expected one of {', '.join(ARM.scenarios)}")
        self._run(self._reset, scenario, seed)

    def table_contacts(self) -> list[str]:
        """Robot links (fingers aside) on the table at the end of the latest step (or reset)."""
        self._require_connected()
        assert self._last is not None
        return list(self._last.table_contacts)

    def ground_truth(self, episode_id: str) -> sim_pb2.GroundTruth:
        self._require_connected()
        return self._run(lambda: messages.ground_truth(self._env, episode_id, self.seed))

    @property
    def sim_time(self) -> float:
        return self._last.sim_time if self._last is not None else 0.0

    def arm_scene(self) -> sim_pb2.ArmScene:
        """The current scenario's geometry (built once with its task; read-only after)."""
        self._require_connected()
        return messages.arm_scene(self._env.scene)

    # --- the worker thread ---------------------------------------------------------------------
    @property
    def _env(self) -> ArmEnv:
        return self._envs[self.scenario]

    def _require_connected(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self.__class__.__name__} is not connected. Run `.connect()` first.")

    def _run(self, fn: Any, *args: Any) -> Any:
        assert self._pool is not None
        return self._pool.submit(fn, *args).result()

    def _reset(self, scenario: str, seed: int) -> None:
        if scenario not in self._envs:
            self._envs[scenario] = ArmEnv(scenario, self.config.camera_width, self.config.camera_height)
        self.scenario, self.seed = scenario, seed
        self._last = self._envs[scenario].reset(seed)

    def _step(self, action: np.ndarray) -> None:
        self._last = self._env.step(action)
