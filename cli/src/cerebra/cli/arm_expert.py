"""Scripted experts for the arm: privileged ground truth -> a 7-D OSC_POSE delta action.

Pure: `lift_action(eef, cube, phase)`, `stack_action(eef, cube_a, cube_b, phase)` and
`pick_place_can_action(eef, can, target, phase)` return the action and the next phase; no I/O. Lift: above the cube (gripper open) -> descend onto it -> close
for a few steps -> lift 20 cm. Stack: the same grasp of cube A, then raise -> carry above cube B ->
lower onto it -> open -> retreat. PickPlaceCan: the same carry, of the can into its bin quadrant.
`python -m cerebra.cli.arm_expert --episodes 50 [--scenario stack]` measures success against a real
lockstep arm sim.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from cerebra.common.arm import ARM, Box
from cerebra.common.armgeometry import UPRIGHT, Frame, Quat, frame, lowest_site_z, tilt, turned, uprighting, wrap, yaw

if TYPE_CHECKING:
    from cerebra.v1.sim_pb2_grpc import SimStub

Vec = tuple[float, float, float]

OSC_MAX_DELTA_M = 0.05   # robosuite OSC_POSE: action 1.0 moves the position goal 5 cm
ABOVE_M = 0.08           # hover height above the cube before descending
GRASP_DEPTH_M = 0.008    # grip site height relative to the cube centre when closing (the tilted fingertips
                         # then clear the table by the safety layer's margin)
XY_TOL_M = 0.01
Z_TOL_M = 0.01
CLOSE_STEPS = 10
LIFT_M = 0.20
CARRY_ABOVE_M = 0.12     # stack: carry height above cube B's centre
STACK_DZ_M = 0.05        # stack: cube A's release height above cube B's centre (half sizes 0.025 + 0.02, + 5 mm)
OPEN_STEPS = 6
DROP_ABOVE_M = 0.10      # pick_place_can: release the can's centre this far above its target marker (the hand
                         # stays clear of the quadrant dividers)
CAN_GRASP_DZ_M = 0.022   # pick_place_can: grip 22 mm above the can's centre (so the hand may pass over a
                         # bin wall by the safety layer's clearance; the fingers still hold the can's upper half)
BIN_CLEAR_M = 0.12       # pick_place_can: carry this far above the release point (clears the bin walls)
GRASP_PHASES = ("above", "descend", "close")   # pick_place_can: the phases it holds the hand upright in
GRASP_TURNS = (0.5, -0.5, 1.0, -1.0)   # pick_place_can: yaw turns (rad) it tries when the grip cannot get low
UPRIGHT_TURN = 0.3       # pick_place_can: at most this much roll/pitch (action units) a step to hold the hand upright


@dataclass(frozen=True)
class Phase:
    name: str = "above"     # above | descend | close | lift
    steps: int = 0          # steps spent in this phase
    lift_z: float = 0.0     # target height of the lift phase


def toward(eef: Vec, target: Vec) -> tuple[float, float, float]:
    """Position part of the action that moves the OSC goal onto `target`, clipped to [-1, 1]."""
    dx, dy, dz = (min(max((t - e) / OSC_MAX_DELTA_M, -1.0), 1.0) for e, t in zip(eef, target, strict=True))
    return (dx, dy, dz)


def action(pos: tuple[float, float, float], gripper: float) -> list[float]:
    return [*pos, 0.0, 0.0, 0.0, gripper]


def _near(a: Vec, b: Vec, xy: float = XY_TOL_M, z: float = Z_TOL_M) -> bool:
    return abs(a[0] - b[0]) <= xy and abs(a[1] - b[1]) <= xy and abs(a[2] - b[2]) <= z


def lift_action(eef: Vec, cube: Vec, phase: Phase, grasp_dz: float = GRASP_DEPTH_M) -> tuple[list[float], Phase]:
    """One control step of the Lift expert (`grasp_dz`: grip height above the object's centre)."""
    opened, closed = ARM.gripper_open, ARM.gripper_close
    if phase.name == "above":
        target = (cube[0], cube[1], cube[2] + ABOVE_M)
        if _near(eef, target):
            return lift_action(eef, cube, Phase("descend"), grasp_dz)
        return action(toward(eef, target), opened), replace(phase, steps=phase.steps + 1)
    if phase.name == "descend":
        target = (cube[0], cube[1], cube[2] + grasp_dz)
        if _near(eef, target, z=0.005):
            return lift_action(eef, cube, Phase("close"), grasp_dz)
        return action(toward(eef, target), opened), replace(phase, steps=phase.steps + 1)
    if phase.name == "close":
        if phase.steps >= CLOSE_STEPS:
            return lift_action(eef, cube, Phase("lift", lift_z=eef[2] + LIFT_M), grasp_dz)
        return action((0.0, 0.0, 0.0), closed), replace(phase, steps=phase.steps + 1)
    target = (eef[0], eef[1], phase.lift_z)
    return action(toward(eef, target), closed), replace(phase, steps=phase.steps + 1)


def place_action(eef: Vec, obj: Vec, goal: Vec, carry_z: float, phase: Phase,
                 grasp_dz: float = GRASP_DEPTH_M) -> tuple[list[float], Phase]:
    """Grasp `obj` as Lift does, raise to `carry_z`, carry over `goal`, lower the grip onto it, open, retreat."""
    opened, closed = ARM.gripper_open, ARM.gripper_close
    if phase.name in ("above", "descend", "close"):
        act, nxt = lift_action(eef, obj, phase, grasp_dz)
        return (act, nxt) if nxt.name != "lift" else place_action(eef, obj, goal, carry_z, Phase("raise"))
    if phase.name == "raise":
        if abs(eef[2] - carry_z) <= Z_TOL_M:
            return place_action(eef, obj, goal, carry_z, Phase("carry"))
        return action(toward(eef, (eef[0], eef[1], carry_z)), closed), replace(phase, steps=phase.steps + 1)
    if phase.name == "carry":
        target = (goal[0], goal[1], carry_z)
        if _near(eef, target, xy=0.005):
            return place_action(eef, obj, goal, carry_z, Phase("lower"))
        return action(toward(eef, target), closed), replace(phase, steps=phase.steps + 1)
    if phase.name == "lower":
        if _near(eef, goal, xy=0.005, z=0.005):
            return place_action(eef, obj, goal, carry_z, Phase("release"))
        return action(toward(eef, goal), closed), replace(phase, steps=phase.steps + 1)
    if phase.name == "release" and phase.steps < OPEN_STEPS:
        return action((0.0, 0.0, 0.0), opened), replace(phase, steps=phase.steps + 1)
    target = (eef[0], eef[1], carry_z)
    return action(toward(eef, target), opened), Phase("retreat", steps=phase.steps + 1 if phase.name == "retreat" else 1)


def stack_action(eef: Vec, cube_a: Vec, cube_b: Vec, phase: Phase) -> tuple[list[float], Phase]:
    """One control step of the Stack expert (cube A onto cube B)."""
    goal = (cube_b[0], cube_b[1], cube_b[2] + STACK_DZ_M)
    return place_action(eef, cube_a, goal, cube_b[2] + CARRY_ABOVE_M, phase)


def pick_place_can_action(eef: Vec, can: Vec, target: Vec, phase: Phase, eef_quat: Quat | None = None,
                          supports: tuple[Box, ...] = ()) -> tuple[list[float], Phase]:
    """One control step of the PickPlaceCan expert: the can into its bin quadrant (`can_target` marker).
    With the hand's orientation it also holds the hand upright while it grasps: tilted, the hand reaches
    further out and down, and next to a bin wall the safety layer then stops the grip above the can."""
    goal = (target[0], target[1], target[2] + DROP_ABOVE_M)
    act, nxt = place_action(eef, can, goal, goal[2] + BIN_CLEAR_M, phase, CAN_GRASP_DZ_M)
    if nxt.name in GRASP_PHASES:   # only there: carried to the far bin, the arm cannot stay upright
        act[3:5] = upright_turn(eef_quat)
        if eef_quat is not None and supports:
            act[5] = grasp_turn(can, frame(eef_quat), supports)
    return act, nxt


def grip_floor(at: Vec, f: Frame, supports: tuple[Box, ...]) -> float:
    """How low the safety layer lets the grip site go over `at` with the hand upright at the yaw of `f`."""
    up = turned(UPRIGHT, 0.0, 0.0, wrap(yaw(f) - yaw(UPRIGHT)))
    return lowest_site_z(ARM.tool_parts, supports, up, at[0], at[0], at[1], at[1], ARM.support_margin_m,
                         ARM.support_side_margin_m)


def grasp_turn(can: Vec, f: Frame, supports: tuple[Box, ...]) -> float:
    """The yaw command (action units) for the grasp: none when the grip can reach its height over the can at
    the present yaw; else toward the first of GRASP_TURNS at which it could (a finger or the hand's long
    side over a bin wall stops the grip above the can)."""
    grip_z = can[2] + CAN_GRASP_DZ_M
    if grip_floor(can, f, supports) <= grip_z:
        return 0.0
    s = ARM.osc_rot_scale_rad
    for t in GRASP_TURNS:
        if grip_floor(can, turned(f, 0.0, 0.0, t), supports) <= grip_z:
            return min(max(t / s, -UPRIGHT_TURN), UPRIGHT_TURN)
    return 0.0


def upright_turn(eef_quat: Quat | None) -> list[float]:
    """Roll and pitch, in action units, that turn the hand toward straight down (none without a quaternion)."""
    if eef_quat is None:
        return [0.0, 0.0]
    f = frame(eef_quat)
    s = ARM.osc_rot_scale_rad
    return [min(max(v / s, -UPRIGHT_TURN), UPRIGHT_TURN) for v in uprighting(f, tilt(f))]


# --- measuring it against a real sim (I/O from here on) -------------------------------------------
EXPERT_SCENARIOS = ("lift", "stack", "pick_place_can")
FINAL_PHASE = {"lift": "lift", "stack": "retreat", "pick_place_can": "retreat"}  # the phase a success counts in


def expert_action(scenario: str, eef: Vec, objects: dict[str, Vec], phase: Phase,
                  eef_quat: Quat | None = None, supports: tuple[Box, ...] = ()) -> tuple[list[float], Phase]:
    """The scenario's expert on named object positions (GroundTruth.objects) and, where known, the hand's
    orientation (the state's eef quaternion) and the scene's supports (ArmScene)."""
    if scenario == "stack":
        return stack_action(eef, objects["cubea"], objects["cubeb"], phase)
    if scenario == "pick_place_can":
        return pick_place_can_action(eef, objects["can"], objects["can_target"], phase, eef_quat, supports)
    return lift_action(eef, objects["cube"], phase)


def run_episode(stub: SimStub, scenario: str, seed: int, max_steps: int) -> tuple[bool, int]:
    """One seeded episode in lockstep: (task success, steps taken)."""
    from cerebra.v1 import sim_pb2

    stub.Reset(sim_pb2.ResetRequest(scenario=scenario, seed=seed))
    phase = Phase()
    for step in range(max_steps):
        gt = stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
        if gt.task_success and phase.name == FINAL_PHASE[scenario] and phase.steps >= 5:
            return True, step
        objects = {o.name: (o.position.x, o.position.y, o.position.z) for o in gt.objects}
        act, phase = expert_action(scenario, (gt.eef_position.x, gt.eef_position.y, gt.eef_position.z),
                                   objects, phase)
        stub.SendAction(sim_pb2.ActionVector(values=act))
    gt = stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
    return bool(gt.task_success), max_steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cerebra.cli.arm_expert", description=__doc__)
    ap.add_argument("--sim", default="", help="address of a lockstep arm sim (default: start one)")
    ap.add_argument("--scenario", default="lift", choices=EXPERT_SCENARIOS)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=300)
    args = ap.parse_args(argv)

    import grpc

    from cerebra.cli.procs import sim_process
    from cerebra.v1 import sim_pb2_grpc

    svc = None
    addr = args.sim
    if not addr:
        svc, addr, _ = sim_process(clock="lockstep", scenario=args.scenario)
        svc.start().wait_ready(120)
    try:
        stub = sim_pb2_grpc.SimStub(grpc.insecure_channel(addr))
        results = [run_episode(stub, args.scenario, args.first_seed + i, args.max_steps)
                   for i in range(args.episodes)]
    finally:
        if svc is not None:
            svc.stop()
    ok = [s for s, _ in results]
    for i, (s, n) in enumerate(results):
        print(f"seed {args.first_seed + i}: {'success' if s else 'FAIL'} in {n} steps", file=sys.stderr)
    succ_steps = sorted(n for s, n in results if s)
    print(json.dumps({"scenario": args.scenario, "episodes": len(ok), "success_rate": round(sum(ok) / max(1, len(ok)), 3),
                      "median_steps": succ_steps[len(succ_steps) // 2] if succ_steps else None}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
