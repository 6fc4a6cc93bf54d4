"""The arm's facts, defined once for every service (beside `robot.MOBILE_BASE`).

A Franka Panda on a table (robosuite), driven by an OSC_POSE controller in delta mode at 20 Hz:
each action is a 7-D vector in [-1, 1] (position delta, axis-angle rotation delta, gripper), which
robosuite scales to at most 5 cm and 0.5 rad per control step. The sim serves it, and answers
`GetRobotSpec` from these values; downstream code follows that spec rather than hard-coded sizes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the world frame, metres."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    name: str = ""

    def contains(self, p: tuple[float, float, float] | list[float]) -> bool:
        return all(lo <= v <= hi for lo, v, hi in zip(self.low, p, self.high, strict=True))


def box_from_proto(b: Any) -> Box:
    """A Box from a sim.proto Box3 (the sim's ArmScene): the cerebellum's scene and the recorder's expert."""
    return Box((float(b.low.x), float(b.low.y), float(b.low.z)), (float(b.high.x), float(b.high.y), float(b.high.z)),
               b.name)


@dataclass(frozen=True)
class Scene:
    """One scenario's geometry as the sim reads it from its model (sim.proto ArmScene)."""

    supports: tuple[Box, ...]        # table tops, bin floors and walls (no robot part may touch them)
    workspace: Box                   # where the end effector may go
    robot_base: tuple[float, float, float]


@dataclass(frozen=True)
class ArmSpec:
    kind: str                       # RobotSpec.kind
    name: str                       # RobotSpec.name
    action_names: tuple[str, ...]
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    state_names: tuple[str, ...]
    camera_names: tuple[str, ...]   # robosuite camera names; observations carry frames by these names
    control_period_s: float
    table_height_m: float           # world z of the table top
    workspace: Box                  # where the end effector may go; eval counts leaving it as a violation
    gripper_open: float             # the gripper action that opens it
    gripper_close: float
    scenarios: tuple[str, ...]      # cerebra scenario names served by the arm
    time_limit_s: dict[str, float]  # suggested episode time limit per scenario, sim seconds
    # The cerebellum's arm safety layer (docs/CONTRACTS.md, "Cerebellum: the arm"):
    osc_pos_scale_m: float          # OSC_POSE output_max: metres of position goal per unit action per step
    osc_rot_scale_rad: float        # ... and radians of rotation goal per unit action per step
    max_tilt_rad: float             # the gripper's approach axis stays within this of straight down
    hand_box: Box                   # the hand (link gripper0_right_hand, fingers aside) in the tool frame (below)
    finger_boxes: tuple[Box, ...]   # the fingers (open: their widest), tips and upper parts, in the tool frame
    hand_clearance_m: float         # the hand's lowest point is kept this much further above a support (OSC lag)
    wall_band_m: float              # this close to the kept box's faces, roll and pitch are removed (they swing the grip site)
    table_margin_m: float           # the predicted end effector stays this far above the table top
    workspace_margin_m: float       # ... and this far inside the workspace box
    rate_cap: tuple[float, ...]     # largest change of each action dimension from one step to the next
    backoff_dz: float               # table contact: the dz action of the back-off (up)
    backoff_steps: int              # ... held for this many control steps after the last contact
    max_turn: float                 # the rotation command's norm stays within this (fast turns drag the grip site)
    max_turn_near_face: float       # ... and within this in the wall band
    max_yaw_rad: float              # the gripper's yaw stays within this of its yaw at the episode's start (wrist range)
    shoulder_height_m: float        # the shoulder (joint 2) above the robot's base
    reach_m: float                  # the end effector stays this close to the shoulder (out of the OSC's reach limits)
    recover_rate: float             # a violated state is brought back at most this fast (action units per step)
    support_margin_m: float         # every part of the hand and fingers stays this far above a support's top
    support_side_margin_m: float    # ... when within this of its footprint sideways (OSC tracking error)
    workspace_height_m: float       # a scenario's workspace reaches this far above its lowest support top

    @property
    def action_dim(self) -> int:
        return len(self.action_names)

    @property
    def tool_parts(self) -> tuple[tuple[tuple[Box, ...], float], ...]:
        """The tool as the safety layer keeps it off the supports: (boxes, extra clearance) per part."""
        return ((self.hand_box,), self.hand_clearance_m), (self.finger_boxes, 0.0)


ARM = ArmSpec(
    kind="arm",
    name="panda",
    action_names=("dx", "dy", "dz", "dax", "day", "daz", "gripper"),
    action_low=(-1.0,) * 7,
    action_high=(1.0,) * 7,
    state_names=("eef_x", "eef_y", "eef_z", "eef_qx", "eef_qy", "eef_qz", "eef_qw", "gripper_q0", "gripper_q1"),
    camera_names=("agentview", "robot0_eye_in_hand"),
    control_period_s=0.05,
    table_height_m=0.8,
    workspace=Box(low=(-0.40, -0.45, 0.80), high=(0.40, 0.45, 1.40)),
    gripper_open=-1.0,
    gripper_close=1.0,
    scenarios=("lift", "stack", "pick_place_can"),
    time_limit_s={"lift": 10.0, "stack": 20.0, "pick_place_can": 20.0},
    osc_pos_scale_m=0.05,
    osc_rot_scale_rad=0.5,
    max_tilt_rad=0.6,   # about 34 degrees
    # The bounding box of the hand's collision mesh in the tool frame: the frame of the state's eef
    # quaternion (robosuite's robot0_eef_quat, the hand body), origin at the grip site, z the approach axis,
    # y the fingers' opening axis (the grip site's own x; robosuite 1.5 Panda, read from the MuJoCo model:
    # x -0.032..0.032, y -0.104..0.100, z -0.123..-0.031), rounded outward. Upright, the hand's lowest
    # point is 3 cm above the grip site; its long side runs along y.
    hand_box=Box(low=(-0.035, -0.105, -0.125), high=(0.035, 0.105, -0.030)),
    # The fingers' collision meshes (open), same frame, from their vertices: the tips reach 1.2 cm past the
    # grip site between y 0.039 and 0.053 either side; above them each finger widens to y 0.068.
    finger_boxes=(Box(low=(-0.011, -0.054, -0.011), high=(0.011, -0.038, 0.013)),
                  Box(low=(-0.011, 0.038, -0.011), high=(0.011, 0.054, 0.013)),
                  Box(low=(-0.011, -0.069, -0.052), high=(0.011, -0.038, -0.011)),
                  Box(low=(-0.011, 0.038, -0.052), high=(0.011, 0.069, -0.011))),
    # The hand (not the fingers) keeps 1 cm more: driven hard, the OSC lags its goal by about that much.
    hand_clearance_m=0.01,
    wall_band_m=0.06,
    table_margin_m=0.008,
    workspace_margin_m=0.02,
    rate_cap=(0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 2.0),   # the gripper acts by sign only: not capped
    backoff_dz=0.5,
    backoff_steps=4,
    max_turn=0.3,          # 0.15 rad a step, 3 rad/s
    max_turn_near_face=0.1,
    max_yaw_rad=1.2,       # joint 7 spans +-2.9 rad about its start of 0.79; the shoulder's turn adds up to 0.6
    shoulder_height_m=0.333,
    reach_m=0.93,          # the grip site of the stretched Panda is about 0.95 m from its shoulder
    recover_rate=0.3,      # 1.5 cm and 0.15 rad a step
    support_margin_m=0.002,
    support_side_margin_m=0.015,
    workspace_height_m=0.6,
)
