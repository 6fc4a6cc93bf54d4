"""`cerebra record` for the arm: the scripted expert (arm_expert.py) drives a lockstep arm sim.

Every control step becomes one LeRobotDataset frame with the feature names of the source system
(docs/CONTRACTS.md, "cerebra record for the arm"): `observation.images.camera1` / `camera2` (the
sim's cameras in RobotSpec order: agentview, eye in hand), `observation.state` (RobotSpec.state_names)
and `action` (the applied, clipped action, RobotSpec.action.names), at the arm's 20 Hz, with one task
string per scenario. Sizes come from the sim's GetRobotSpec, not from constants here. Only episodes
that end in the task's own success are kept; the sidecar and resume are the mobile recorder's.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import grpc
import numpy as np

from cerebra.cli.arm_expert import EXPERT_SCENARIOS, FINAL_PHASE, Phase, expert_action
from cerebra.cli.dataset import INFO, SIDE_CAR, Sidecar, create_lerobot, resume_lerobot, stamp_info
from cerebra.cli.features import RecordError, decode_image
from cerebra.cli.recording import Episode
from cerebra.cli.recordsession import Session, report, start_sim
from cerebra.cli.stackclient import StackClient, StackError
from cerebra.common.arm import box_from_proto
from cerebra.v1 import sim_pb2

# The instruction stored with every frame of a scenario's episodes (robosuite: cube A red, cube B green).
ARM_TASKS = {
    "lift": "lift the cube",
    "stack": "stack the red cube on the green cube",
    "pick_place_can": "put the can in its bin",
}
CAMERA_KEYS = ("observation.images.camera1", "observation.images.camera2")
SETTLE_STEPS = 5  # steps in the expert's final phase (holding the lift, retreating) before success counts


@dataclass(frozen=True)
class ArmFormat:
    """What an arm frame holds, from the sim's RobotSpec, and the stored image size (width, height)."""

    size: tuple[int, int]
    cameras: tuple[str, ...]
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    fps: int
    robot: str

    def info(self) -> dict[str, Any]:
        """The "cerebra" key of meta/info.json: which sim camera each image feature holds."""
        return {"robot": self.robot, "cameras": dict(zip(CAMERA_KEYS, self.cameras, strict=False)),
                "state_names": list(self.state_names), "action_names": list(self.action_names)}


def arm_format(spec: Any, size: tuple[int, int] | None) -> ArmFormat:
    """ArmFormat from a `cerebra.v1.RobotSpec`; size None -> the sim's camera size."""
    if spec.kind != "arm":
        raise RecordError(f"the sim serves a {spec.kind or 'mobile_base'} ({spec.name}), not an arm; start it "
                          "with an arm scenario (cerebra-sim --scenario lift) or leave --sim-addr out")
    if len(spec.cameras) < len(CAMERA_KEYS):
        raise RecordError(f"the arm sim has {len(spec.cameras)} cameras, the dataset needs {len(CAMERA_KEYS)}")
    cams = tuple(c.name for c in spec.cameras[: len(CAMERA_KEYS)])
    native = (int(spec.cameras[0].width), int(spec.cameras[0].height))
    fps = round(1.0 / spec.action.control_period_s) if spec.action.control_period_s > 0 else 20
    return ArmFormat(size or native, cams, tuple(spec.state_names), tuple(spec.action.names), fps, spec.name)


def arm_features(fmt: ArmFormat) -> dict[str, dict[str, Any]]:
    w, h = fmt.size
    image = {"dtype": "image", "shape": (h, w, 3), "names": ["height", "width", "channels"]}
    return {
        **{key: dict(image) for key in CAMERA_KEYS},
        "observation.state": {"dtype": "float32", "shape": (len(fmt.state_names),), "names": list(fmt.state_names)},
        "action": {"dtype": "float32", "shape": (len(fmt.action_names),), "names": list(fmt.action_names)},
    }


def arm_frame(obs: Any, action: list[float], task: str, fmt: ArmFormat) -> dict[str, Any]:
    """One dataset frame: the observation's named (upright) camera frames and state, and the action applied."""
    by_name = {f.name: f for f in obs.frames}
    missing = [c for c in fmt.cameras if c not in by_name]
    if missing:
        raise RecordError(f"the sim's observation has no frame named {missing[0]!r}")
    state = np.asarray(obs.state.values, dtype=np.float32)
    if state.shape != (len(fmt.state_names),):
        raise RecordError(f"the sim's state has {state.size} values, its RobotSpec names {len(fmt.state_names)}")
    images = {key: decode_image(by_name[cam].jpeg, fmt.size) for key, cam in zip(CAMERA_KEYS, fmt.cameras,
                                                                                  strict=False)}
    return {**images, "observation.state": state,
            "action": np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0), "task": task}


# ---------------------------------------------------------------- talking to the sim


def robot_spec(client: StackClient) -> Any:
    try:
        return client.sim.GetRobotSpec(sim_pb2.GetRobotSpecRequest(), timeout=10)
    except grpc.RpcError as err:
        raise RecordError(f"sim GetRobotSpec at {client.sim_addr} failed: {err.code().name} {err.details()}") from None


def reset_arm(client: StackClient, scenario: str, seed: int) -> tuple[Any, Any]:
    """Reset -> (arena, first observation of the new episode)."""
    arena = client.reset(scenario, seed).arena
    obs = client.wait_obs(lambda o: o.episode_id == arena.episode_id, 30.0)
    if obs is None:
        raise StackError(f"no observation from the sim at {client.sim_addr} after Reset")
    return arena, obs


def step_arm(client: StackClient, values: list[float]) -> tuple[Any, Any]:
    """SendAction (lockstep: one control period) -> (ack, the observation it published)."""
    try:
        ack = client.sim.SendAction(sim_pb2.ActionVector(values=values), timeout=30)
    except grpc.RpcError as err:
        raise StackError(f"sim SendAction at {client.sim_addr} failed: {err.code().name} {err.details()}") from None
    obs = client.wait_obs(lambda o: o.seq >= ack.seq, 30.0)
    if obs is None:
        raise StackError(f"no observation from the sim at {client.sim_addr} after SendAction")
    return ack, obs


def _position(v: Any) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))


def _quat(obs: Any, fmt: ArmFormat) -> tuple[float, float, float, float] | None:
    """The hand's orientation from the observation's state (None when the spec names no eef quaternion)."""
    names = ("eef_qx", "eef_qy", "eef_qz", "eef_qw")
    if not all(n in fmt.state_names for n in names):
        return None
    q = [float(obs.state.values[fmt.state_names.index(n)]) for n in names]
    return (q[0], q[1], q[2], q[3])


def run_arm_episode(client: StackClient, scenario: str, seed: int, fmt: ArmFormat, period_s: float) -> Episode:
    """One expert episode: 'success' once the task's check holds after the expert's last phase settled."""
    ep = Episode(seed, ARM_TASKS[scenario])
    arena, obs = reset_arm(client, scenario, seed)
    max_steps = max(1, round(float(arena.time_limit_s or 20.0) / period_s))
    phase = Phase()
    supports = tuple(box_from_proto(b) for b in arena.arm_scene.supports)
    for _ in range(max_steps):
        gt = client.ground_truth()
        ep.sim_time = gt.sim_time
        if gt.task_success and phase.name == FINAL_PHASE[scenario] and phase.steps >= SETTLE_STEPS:
            ep.outcome = "success"
            return ep
        objects = {o.name: _position(o.position) for o in gt.objects}
        act, phase = expert_action(scenario, _position(gt.eef_position), objects, phase, _quat(obs, fmt), supports)
        ack, next_obs = step_arm(client, act)
        ep.frames.append(arm_frame(obs, list(ack.values), ep.task, fmt))
        obs = next_obs
    ep.outcome = "time limit"
    return ep


# ---------------------------------------------------------------- the dataset and the run


def _wanted(args: argparse.Namespace, fmt: ArmFormat) -> dict[str, Any]:
    return {"scenario": args.scenario, "source": "expert", "robot": fmt.robot, "image_size": list(fmt.size),
            "cameras": list(fmt.cameras), "state_names": list(fmt.state_names), "fps": fmt.fps}


def open_arm_dataset(out: Path, args: argparse.Namespace, fmt: ArmFormat) -> tuple[Any, Sidecar]:
    """Create a new arm dataset at `out`, or resume the one there when it was recorded the same way."""
    want = _wanted(args, fmt)
    sidecar = Sidecar.load(out) if out.is_dir() else None
    if sidecar is None and (out / INFO).exists():
        raise RecordError(f"--out {out} holds a LeRobot dataset that cerebra record did not write "
                          f"(no {SIDE_CAR}); choose another --out")
    if sidecar is not None:
        have = {k: sidecar.data.get(k) for k in want}
        if have != want:
            raise RecordError(f"--out {out} was recorded with {have}, not {want}; use another --out")
        ds = resume_lerobot(out, sidecar)
        features = ds.meta.features
        for key, spec in arm_features(fmt).items():
            if key not in features or tuple(features[key]["shape"]) != tuple(spec["shape"]):
                raise RecordError(f"--out {out}: feature {key} differs from what this recorder writes")
        return ds, sidecar
    repo_id = args.repo_id or f"cerebra/{args.scenario}_expert"
    ds = create_lerobot(out, repo_id, fmt.fps, arm_features(fmt), f"cerebra_{fmt.robot}")
    stamp_info(out, fmt)
    sidecar = Sidecar(out / SIDE_CAR, {"repo_id": repo_id, **fmt.info(), **want,
                                                     "kept": {}, "rejected": {}, "pending": None})
    sidecar.save()
    return ds, sidecar


def check_arm_args(args: argparse.Namespace) -> None:
    if args.source != "expert":
        raise RecordError("the arm records with --source expert only (no arm stack to record yet)")
    if args.scenario not in EXPERT_SCENARIOS:
        raise RecordError(f"no scripted expert for {args.scenario!r}; arm scenarios: {', '.join(EXPERT_SCENARIOS)}")


def run_arm(args: argparse.Namespace, out: Path) -> int:
    """The arm recording: start (or connect to) a lockstep arm sim, record, finalise, report."""
    check_arm_args(args)
    sim_proc, addr = (None, args.sim_addr) if args.sim_addr else start_sim(args.scenario)
    client = StackClient(addr)
    session = None
    t0 = time.monotonic()
    try:
        try:
            client.ensure_reachable()
            spec = robot_spec(client)
            fmt = arm_format(spec, args.image_size)
            client.watch_observations(omit_image=False)
        except StackError as err:
            raise RecordError(str(err)) from None
        ds, sidecar = open_arm_dataset(out, args, fmt)
        session = Session(args, ds, sidecar, fmt, out)
        period = float(spec.action.control_period_s or 0.05)
        t0 = time.monotonic()
        interrupted = not session.record(lambda seed: run_arm_episode(client, args.scenario, seed, fmt, period))
    finally:
        if session is not None:
            session.ds.finalize()
            stamp_info(out, session.fmt)
        client.close()
        if sim_proc is not None:
            sim_proc.stop()
    return report(session, time.monotonic() - t0, interrupted, fps=fmt.fps)

