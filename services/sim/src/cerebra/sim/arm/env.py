"""One robosuite task with a Panda under OSC_POSE at 20 Hz: build, seed, step, read out.

Not thread-safe, and bound to the thread that built it (its EGL context is current there):
the arm engine drives every `ArmEnv` from one worker thread.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from cerebra.common.arm import ARM, Scene
from cerebra.sim.arm import compat
from cerebra.sim.arm.counters import EpisodeCounters
from cerebra.sim.arm.scene import read_scene, support_geoms

log = logging.getLogger("cerebra.sim.arm")

ENV_CLASSES = {"lift": "Lift", "stack": "Stack", "pick_place_can": "PickPlaceCan"}
BASE_BODY = "robot0_base"
_STATE_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


@dataclass(frozen=True)
class Pose:
    name: str
    position: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]


@dataclass(frozen=True)
class StepOut:
    """What one observation needs: upright RGB images by camera name, the 9-D state, the table contacts."""

    images: dict[str, np.ndarray]   # the cameras rendered at this step (ArmEnv.render)
    state: np.ndarray
    sim_time: float
    table_contacts: tuple[str, ...] = ()


def _make(scenario: str, width: int, height: int, seed: int) -> Any:
    compat.apply()
    import robosuite

    return robosuite.make(
        ENV_CLASSES[scenario], robots="Panda",
        controller_configs=robosuite.load_composite_controller_config(controller="BASIC"),
        has_renderer=False, has_offscreen_renderer=True, use_camera_obs=True,
        camera_names=list(ARM.camera_names), camera_heights=height, camera_widths=width,
        control_freq=round(1.0 / ARM.control_period_s), hard_reset=False, ignore_done=True,
        reward_shaping=False, seed=seed)


def tune_rendering(env: Any) -> None:
    """Shadows, reflections and multisampling off: about 3x faster on a CPU renderer, same scene."""
    ctx = env.sim._render_context_offscreen
    env.sim.model._model.vis.quality.offsamples = 0
    ctx.scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    ctx.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    ctx.con.free()
    ctx._set_mujoco_context_and_buffers()  # re-create the framebuffer without samples


def _reseed(env: Any, seed: int) -> None:
    """Point robosuite's one RNG (robot init noise, object placement) at a fresh seeded generator."""
    rng = np.random.default_rng(seed)
    env.rng = rng
    stack = [env.placement_initializer]
    while stack:
        sampler = stack.pop()
        sampler.rng = rng
        stack.extend(getattr(sampler, "samplers", {}).values())


def upright(img: np.ndarray) -> np.ndarray:
    """robosuite (OpenGL) images come bottom row first."""
    return np.ascontiguousarray(img[::-1])


def render_only(env: Any, cameras: tuple[str, ...], wanted: Any) -> None:
    """Make robosuite's camera observables render only the cameras in `wanted()` (a set, read at each
    sample); the others read as black. The observables' sampling clock is left alone, so a camera
    rendered at a step gives the very image it gave when every camera rendered at every step."""
    for cam in cameras:
        observable = env._observables[f"{cam}_image"]
        real, blank = observable._sensor, np.zeros_like(observable._current_observed_value, dtype=np.uint8)

        def sensor(obs_cache: dict[str, Any], real: Any = real, cam: str = cam, blank: np.ndarray = blank) -> Any:
            return real(obs_cache) if cam in wanted() else blank

        sensor.__modality__ = real.__modality__  # type: ignore[attr-defined]
        observable._sensor = sensor


class ArmEnv:
    def __init__(self, scenario: str, width: int, height: int) -> None:
        self.scenario = scenario
        self.env = _make(scenario, width, height, 0)
        tune_rendering(self.env)
        # The cameras the next step (or reset) renders: the engine sets them from its subscribers' needs.
        self.render: frozenset[str] = frozenset(ARM.camera_names)
        render_only(self.env, ARM.camera_names, lambda: self.render)
        self._obs: dict[str, Any] = {}
        self.counters = EpisodeCounters()
        model = self.env.sim.model
        names = [model.geom_id2name(i) or "" for i in range(model.ngeom)]
        self._support = set(support_geoms(model._model))
        mujoco.mj_forward(model._model, self.env.sim.data._data)
        self.scene: Scene = read_scene(model._model, self.env.sim.data._data, BASE_BODY)
        self._link_geoms = {i: n for i, n in enumerate(names)
                            if n.startswith(("robot0_", "gripper0_")) and "finger" not in n}

    def close(self) -> None:
        self.env.close()

    @property
    def raw(self) -> Any:
        return self.env

    def reset(self, seed: int) -> StepOut:
        """A new episode; its first observation renders every camera."""
        self.render = frozenset(ARM.camera_names)
        _reseed(self.env, seed)
        self._obs = self.env.reset()
        self.counters = EpisodeCounters()
        return self._out(tuple(self.table_contacts()))

    def step(self, action: np.ndarray, render: frozenset[str] | None = None) -> StepOut:
        """One control step rendering the cameras `render` (None: all); the episode counters see its end state."""
        self.render = frozenset(ARM.camera_names) if render is None else render
        self._obs, _, _, _ = self.env.step(action)
        contacts = tuple(self.table_contacts())
        self.counters.count(self.sim_time, self.scene.workspace.contains(self.eef_position()), bool(contacts),
                            self.task_success())
        return self._out(contacts)

    def _out(self, contacts: tuple[str, ...]) -> StepOut:
        images = {cam: upright(self._obs[f"{cam}_image"]) for cam in ARM.camera_names if cam in self.render}
        state = np.concatenate([np.asarray(self._obs[k], dtype=np.float64) for k in _STATE_KEYS])
        return StepOut(images=images, state=state, sim_time=self.sim_time, table_contacts=contacts)

    @property
    def sim_time(self) -> float:
        return round(self.env.timestep * ARM.control_period_s, 9)

    # --- privileged ground truth -------------------------------------------------------------
    def _task_objects(self) -> list[Any]:
        env = self.env
        if self.scenario == "lift":
            return [env.cube]
        if self.scenario == "stack":
            return [env.cubeA, env.cubeB]
        return [obj for obj in env.objects if obj.name == env.obj_to_use]  # PickPlaceCan: the can only

    def _body_pose(self, name: str, body: str) -> Pose:
        data = self.env.sim.data
        bid = self.env.sim.model.body_name2id(body)
        p, q = data.body_xpos[bid], data.body_xquat[bid]
        return Pose(name, (float(p[0]), float(p[1]), float(p[2])),
                    (float(q[0]), float(q[1]), float(q[2]), float(q[3])))

    def object_poses(self) -> list[Pose]:
        """Task objects; PickPlaceCan adds `can_target` (the marker at the centre of the can's bin quadrant)."""
        poses = [self._body_pose(obj.name.lower(), obj.root_body) for obj in self._task_objects()]
        if self.scenario == "pick_place_can":
            marker = next(v for v in self.env.visual_objects if v.name == f"Visual{self.env.obj_to_use}")
            poses.append(self._body_pose(f"{self.env.obj_to_use.lower()}_target", marker.root_body))
        return poses

    def eef_position(self) -> tuple[float, float, float]:
        p = self.env.sim.data.site_xpos[self.env.robots[0].eef_site_id["right"]]
        return (float(p[0]), float(p[1]), float(p[2]))

    def task_success(self) -> bool:
        return bool(self.env._check_success())

    def table_contacts(self) -> list[str]:
        """Names of robot links (fingers aside) in contact with the table or a bin now, sorted."""
        data = self.env.sim.data._data
        hits = set()
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            for link, other in ((g1, g2), (g2, g1)):
                if link in self._link_geoms and other in self._support:
                    hits.add(self._link_geoms[link].removesuffix("_collision").removesuffix("_visual"))
        return sorted(hits)
