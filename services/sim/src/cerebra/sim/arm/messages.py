"""Protobuf messages of the arm sim: robot spec, observation, ground truth, arena."""

from __future__ import annotations

from cerebra.common.arm import ARM, Box, Scene
from cerebra.sim.arm.env import ArmEnv, StepOut
from cerebra.sim.jpeg import encode_jpeg
from cerebra.v1 import sim_pb2


def robot_spec(width: int, height: int) -> sim_pb2.RobotSpec:
    action = sim_pb2.ActionSpec(dim=ARM.action_dim, names=list(ARM.action_names), low=list(ARM.action_low),
                                high=list(ARM.action_high), control_period_s=ARM.control_period_s)
    cameras = [sim_pb2.CameraSpec(name=c, width=width, height=height) for c in ARM.camera_names]
    return sim_pb2.RobotSpec(kind=ARM.kind, name=ARM.name, action=action, state_names=list(ARM.state_names),
                             cameras=cameras, scenarios=list(ARM.scenarios))


def observation(out: StepOut, episode_id: str, jpeg_quality: int) -> sim_pb2.Observation:
    frames = [sim_pb2.CameraFrame(jpeg=encode_jpeg(img, jpeg_quality), width=img.shape[1], height=img.shape[0],
                                  stamp=out.sim_time, name=name) for name, img in out.images.items()]
    state = sim_pb2.StateVector(names=list(ARM.state_names), values=out.state.tolist())
    return sim_pb2.Observation(sim_time=out.sim_time, episode_id=episode_id, frames=frames, state=state,
                               table_contacts=list(out.table_contacts))


def ground_truth(env: ArmEnv, episode_id: str, seed: int) -> sim_pb2.GroundTruth:
    objects = [sim_pb2.ObjectPose(name=p.name, position=sim_pb2.Vec3(x=p.position[0], y=p.position[1],
                                                                     z=p.position[2]),
                                  qw=p.quat_wxyz[0], qx=p.quat_wxyz[1], qy=p.quat_wxyz[2], qz=p.quat_wxyz[3])
               for p in env.object_poses()]
    eef, n = env.eef_position(), env.counters
    return sim_pb2.GroundTruth(
        episode_id=episode_id, scenario=env.scenario, seed=seed, sim_time=env.sim_time, objects=objects,
        eef_position=sim_pb2.Vec3(x=eef[0], y=eef[1], z=eef[2]), task_success=env.task_success(),
        table_contacts=env.table_contacts(), eef_in_workspace=env.scene.workspace.contains(eef),
        workspace_violation_steps=n.workspace_violation_steps, table_contact_steps=n.table_contact_steps,
        steps=n.steps, task_success_time=n.task_success_time)


def _vec(p: tuple[float, float, float]) -> sim_pb2.Vec3:
    return sim_pb2.Vec3(x=p[0], y=p[1], z=p[2])


def _box(b: Box) -> sim_pb2.Box3:
    return sim_pb2.Box3(name=b.name, low=_vec(b.low), high=_vec(b.high))


def arm_scene(scene: Scene) -> sim_pb2.ArmScene:
    return sim_pb2.ArmScene(supports=[_box(b) for b in scene.supports], workspace=_box(scene.workspace),
                            robot_base=_vec(scene.robot_base))


def arena(scenario: str, seed: int, episode_id: str, scene: Scene) -> sim_pb2.Arena:
    return sim_pb2.Arena(scenario=scenario, seed=seed, episode_id=episode_id,
                         time_limit_s=ARM.time_limit_s[scenario], control_period_s=ARM.control_period_s,
                         arm_scene=arm_scene(scene))
