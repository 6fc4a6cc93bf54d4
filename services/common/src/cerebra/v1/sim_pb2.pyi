from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class FrameMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FRAMES_ALL: _ClassVar[FrameMode]
    FRAMES_NONE: _ClassVar[FrameMode]
    FRAMES_EVERY_N: _ClassVar[FrameMode]
    FRAMES_ON_REQUEST: _ClassVar[FrameMode]
FRAMES_ALL: FrameMode
FRAMES_NONE: FrameMode
FRAMES_EVERY_N: FrameMode
FRAMES_ON_REQUEST: FrameMode

class StreamObservationsRequest(_message.Message):
    __slots__ = ("omit_image", "frames", "subscriber_id", "subscriber_kind")
    OMIT_IMAGE_FIELD_NUMBER: _ClassVar[int]
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    SUBSCRIBER_ID_FIELD_NUMBER: _ClassVar[int]
    SUBSCRIBER_KIND_FIELD_NUMBER: _ClassVar[int]
    omit_image: bool
    frames: FrameSubscription
    subscriber_id: str
    subscriber_kind: str
    def __init__(self, omit_image: _Optional[bool] = ..., frames: _Optional[_Union[FrameSubscription, _Mapping]] = ..., subscriber_id: _Optional[str] = ..., subscriber_kind: _Optional[str] = ...) -> None: ...

class FrameSubscription(_message.Message):
    __slots__ = ("mode", "cameras", "every_n")
    MODE_FIELD_NUMBER: _ClassVar[int]
    CAMERAS_FIELD_NUMBER: _ClassVar[int]
    EVERY_N_FIELD_NUMBER: _ClassVar[int]
    mode: FrameMode
    cameras: _containers.RepeatedScalarFieldContainer[str]
    every_n: int
    def __init__(self, mode: _Optional[_Union[FrameMode, str]] = ..., cameras: _Optional[_Iterable[str]] = ..., every_n: _Optional[int] = ...) -> None: ...

class RequestFramesRequest(_message.Message):
    __slots__ = ("subscriber_id", "cameras")
    SUBSCRIBER_ID_FIELD_NUMBER: _ClassVar[int]
    CAMERAS_FIELD_NUMBER: _ClassVar[int]
    subscriber_id: str
    cameras: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, subscriber_id: _Optional[str] = ..., cameras: _Optional[_Iterable[str]] = ...) -> None: ...

class RequestFramesResponse(_message.Message):
    __slots__ = ("seq",)
    SEQ_FIELD_NUMBER: _ClassVar[int]
    seq: int
    def __init__(self, seq: _Optional[int] = ...) -> None: ...

class CameraFrame(_message.Message):
    __slots__ = ("jpeg", "width", "height", "stamp", "name")
    JPEG_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    STAMP_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    jpeg: bytes
    width: int
    height: int
    stamp: float
    name: str
    def __init__(self, jpeg: _Optional[bytes] = ..., width: _Optional[int] = ..., height: _Optional[int] = ..., stamp: _Optional[float] = ..., name: _Optional[str] = ...) -> None: ...

class LaserScan(_message.Message):
    __slots__ = ("angle_min", "angle_max", "angle_increment", "range_min", "range_max", "ranges", "stamp")
    ANGLE_MIN_FIELD_NUMBER: _ClassVar[int]
    ANGLE_MAX_FIELD_NUMBER: _ClassVar[int]
    ANGLE_INCREMENT_FIELD_NUMBER: _ClassVar[int]
    RANGE_MIN_FIELD_NUMBER: _ClassVar[int]
    RANGE_MAX_FIELD_NUMBER: _ClassVar[int]
    RANGES_FIELD_NUMBER: _ClassVar[int]
    STAMP_FIELD_NUMBER: _ClassVar[int]
    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: _containers.RepeatedScalarFieldContainer[float]
    stamp: float
    def __init__(self, angle_min: _Optional[float] = ..., angle_max: _Optional[float] = ..., angle_increment: _Optional[float] = ..., range_min: _Optional[float] = ..., range_max: _Optional[float] = ..., ranges: _Optional[_Iterable[float]] = ..., stamp: _Optional[float] = ...) -> None: ...

class Odometry(_message.Message):
    __slots__ = ("x", "y", "yaw", "v", "omega", "stamp")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    YAW_FIELD_NUMBER: _ClassVar[int]
    V_FIELD_NUMBER: _ClassVar[int]
    OMEGA_FIELD_NUMBER: _ClassVar[int]
    STAMP_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    yaw: float
    v: float
    omega: float
    stamp: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., yaw: _Optional[float] = ..., v: _Optional[float] = ..., omega: _Optional[float] = ..., stamp: _Optional[float] = ...) -> None: ...

class Observation(_message.Message):
    __slots__ = ("sim_time", "seq", "episode_id", "frame", "scan", "odom", "frames", "state", "table_contacts")
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    SCAN_FIELD_NUMBER: _ClassVar[int]
    ODOM_FIELD_NUMBER: _ClassVar[int]
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    TABLE_CONTACTS_FIELD_NUMBER: _ClassVar[int]
    sim_time: float
    seq: int
    episode_id: str
    frame: CameraFrame
    scan: LaserScan
    odom: Odometry
    frames: _containers.RepeatedCompositeFieldContainer[CameraFrame]
    state: StateVector
    table_contacts: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, sim_time: _Optional[float] = ..., seq: _Optional[int] = ..., episode_id: _Optional[str] = ..., frame: _Optional[_Union[CameraFrame, _Mapping]] = ..., scan: _Optional[_Union[LaserScan, _Mapping]] = ..., odom: _Optional[_Union[Odometry, _Mapping]] = ..., frames: _Optional[_Iterable[_Union[CameraFrame, _Mapping]]] = ..., state: _Optional[_Union[StateVector, _Mapping]] = ..., table_contacts: _Optional[_Iterable[str]] = ...) -> None: ...

class StateVector(_message.Message):
    __slots__ = ("names", "values")
    NAMES_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    names: _containers.RepeatedScalarFieldContainer[str]
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, names: _Optional[_Iterable[str]] = ..., values: _Optional[_Iterable[float]] = ...) -> None: ...

class ActionVector(_message.Message):
    __slots__ = ("values",)
    VALUES_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, values: _Optional[_Iterable[float]] = ...) -> None: ...

class ActionAck(_message.Message):
    __slots__ = ("values", "clipped", "sim_time", "seq")
    VALUES_FIELD_NUMBER: _ClassVar[int]
    CLIPPED_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    clipped: bool
    sim_time: float
    seq: int
    def __init__(self, values: _Optional[_Iterable[float]] = ..., clipped: _Optional[bool] = ..., sim_time: _Optional[float] = ..., seq: _Optional[int] = ...) -> None: ...

class ActionSpec(_message.Message):
    __slots__ = ("dim", "names", "low", "high", "control_period_s")
    DIM_FIELD_NUMBER: _ClassVar[int]
    NAMES_FIELD_NUMBER: _ClassVar[int]
    LOW_FIELD_NUMBER: _ClassVar[int]
    HIGH_FIELD_NUMBER: _ClassVar[int]
    CONTROL_PERIOD_S_FIELD_NUMBER: _ClassVar[int]
    dim: int
    names: _containers.RepeatedScalarFieldContainer[str]
    low: _containers.RepeatedScalarFieldContainer[float]
    high: _containers.RepeatedScalarFieldContainer[float]
    control_period_s: float
    def __init__(self, dim: _Optional[int] = ..., names: _Optional[_Iterable[str]] = ..., low: _Optional[_Iterable[float]] = ..., high: _Optional[_Iterable[float]] = ..., control_period_s: _Optional[float] = ...) -> None: ...

class CameraSpec(_message.Message):
    __slots__ = ("name", "width", "height")
    NAME_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    name: str
    width: int
    height: int
    def __init__(self, name: _Optional[str] = ..., width: _Optional[int] = ..., height: _Optional[int] = ...) -> None: ...

class GetRobotSpecRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class RobotSpec(_message.Message):
    __slots__ = ("kind", "name", "action", "state_names", "cameras", "scenarios")
    KIND_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    STATE_NAMES_FIELD_NUMBER: _ClassVar[int]
    CAMERAS_FIELD_NUMBER: _ClassVar[int]
    SCENARIOS_FIELD_NUMBER: _ClassVar[int]
    kind: str
    name: str
    action: ActionSpec
    state_names: _containers.RepeatedScalarFieldContainer[str]
    cameras: _containers.RepeatedCompositeFieldContainer[CameraSpec]
    scenarios: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, kind: _Optional[str] = ..., name: _Optional[str] = ..., action: _Optional[_Union[ActionSpec, _Mapping]] = ..., state_names: _Optional[_Iterable[str]] = ..., cameras: _Optional[_Iterable[_Union[CameraSpec, _Mapping]]] = ..., scenarios: _Optional[_Iterable[str]] = ...) -> None: ...

class Twist(_message.Message):
    __slots__ = ("linear_x", "angular_z")
    LINEAR_X_FIELD_NUMBER: _ClassVar[int]
    ANGULAR_Z_FIELD_NUMBER: _ClassVar[int]
    linear_x: float
    angular_z: float
    def __init__(self, linear_x: _Optional[float] = ..., angular_z: _Optional[float] = ...) -> None: ...

class TwistAck(_message.Message):
    __slots__ = ("linear_x", "angular_z", "clamped", "sim_time", "seq")
    LINEAR_X_FIELD_NUMBER: _ClassVar[int]
    ANGULAR_Z_FIELD_NUMBER: _ClassVar[int]
    CLAMPED_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    linear_x: float
    angular_z: float
    clamped: bool
    sim_time: float
    seq: int
    def __init__(self, linear_x: _Optional[float] = ..., angular_z: _Optional[float] = ..., clamped: _Optional[bool] = ..., sim_time: _Optional[float] = ..., seq: _Optional[int] = ...) -> None: ...

class ResetRequest(_message.Message):
    __slots__ = ("scenario", "seed")
    SCENARIO_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    scenario: str
    seed: int
    def __init__(self, scenario: _Optional[str] = ..., seed: _Optional[int] = ...) -> None: ...

class ResetResponse(_message.Message):
    __slots__ = ("episode_id", "arena")
    EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    ARENA_FIELD_NUMBER: _ClassVar[int]
    episode_id: str
    arena: Arena
    def __init__(self, episode_id: _Optional[str] = ..., arena: _Optional[_Union[Arena, _Mapping]] = ...) -> None: ...

class GetGroundTruthRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Pose2D(_message.Message):
    __slots__ = ("x", "y", "yaw")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    YAW_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    yaw: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., yaw: _Optional[float] = ...) -> None: ...

class Collision(_message.Message):
    __slots__ = ("sim_time", "robot_vx", "robot_vy", "other_vx", "other_vy", "normal_x", "normal_y")
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    WITH_FIELD_NUMBER: _ClassVar[int]
    ROBOT_VX_FIELD_NUMBER: _ClassVar[int]
    ROBOT_VY_FIELD_NUMBER: _ClassVar[int]
    OTHER_VX_FIELD_NUMBER: _ClassVar[int]
    OTHER_VY_FIELD_NUMBER: _ClassVar[int]
    NORMAL_X_FIELD_NUMBER: _ClassVar[int]
    NORMAL_Y_FIELD_NUMBER: _ClassVar[int]
    sim_time: float
    robot_vx: float
    robot_vy: float
    other_vx: float
    other_vy: float
    normal_x: float
    normal_y: float
    def __init__(self, sim_time: _Optional[float] = ..., robot_vx: _Optional[float] = ..., robot_vy: _Optional[float] = ..., other_vx: _Optional[float] = ..., other_vy: _Optional[float] = ..., normal_x: _Optional[float] = ..., normal_y: _Optional[float] = ..., **kwargs) -> None: ...

class GroundTruth(_message.Message):
    __slots__ = ("episode_id", "scenario", "seed", "sim_time", "robot", "target", "distance_to_target", "within_reach", "at_rest", "reached", "collisions", "path_length", "reach", "obstacles", "speed", "objects", "eef_position", "task_success", "table_contacts", "eef_in_workspace", "workspace_violation_steps", "table_contact_steps", "steps", "task_success_time")
    EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_TO_TARGET_FIELD_NUMBER: _ClassVar[int]
    WITHIN_REACH_FIELD_NUMBER: _ClassVar[int]
    AT_REST_FIELD_NUMBER: _ClassVar[int]
    REACHED_FIELD_NUMBER: _ClassVar[int]
    COLLISIONS_FIELD_NUMBER: _ClassVar[int]
    PATH_LENGTH_FIELD_NUMBER: _ClassVar[int]
    REACH_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    SPEED_FIELD_NUMBER: _ClassVar[int]
    OBJECTS_FIELD_NUMBER: _ClassVar[int]
    EEF_POSITION_FIELD_NUMBER: _ClassVar[int]
    TASK_SUCCESS_FIELD_NUMBER: _ClassVar[int]
    TABLE_CONTACTS_FIELD_NUMBER: _ClassVar[int]
    EEF_IN_WORKSPACE_FIELD_NUMBER: _ClassVar[int]
    WORKSPACE_VIOLATION_STEPS_FIELD_NUMBER: _ClassVar[int]
    TABLE_CONTACT_STEPS_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    TASK_SUCCESS_TIME_FIELD_NUMBER: _ClassVar[int]
    episode_id: str
    scenario: str
    seed: int
    sim_time: float
    robot: Pose2D
    target: Pose2D
    distance_to_target: float
    within_reach: bool
    at_rest: bool
    reached: bool
    collisions: _containers.RepeatedCompositeFieldContainer[Collision]
    path_length: float
    reach: float
    obstacles: _containers.RepeatedCompositeFieldContainer[Shape]
    speed: float
    objects: _containers.RepeatedCompositeFieldContainer[ObjectPose]
    eef_position: Vec3
    task_success: bool
    table_contacts: _containers.RepeatedScalarFieldContainer[str]
    eef_in_workspace: bool
    workspace_violation_steps: int
    table_contact_steps: int
    steps: int
    task_success_time: float
    def __init__(self, episode_id: _Optional[str] = ..., scenario: _Optional[str] = ..., seed: _Optional[int] = ..., sim_time: _Optional[float] = ..., robot: _Optional[_Union[Pose2D, _Mapping]] = ..., target: _Optional[_Union[Pose2D, _Mapping]] = ..., distance_to_target: _Optional[float] = ..., within_reach: _Optional[bool] = ..., at_rest: _Optional[bool] = ..., reached: _Optional[bool] = ..., collisions: _Optional[_Iterable[_Union[Collision, _Mapping]]] = ..., path_length: _Optional[float] = ..., reach: _Optional[float] = ..., obstacles: _Optional[_Iterable[_Union[Shape, _Mapping]]] = ..., speed: _Optional[float] = ..., objects: _Optional[_Iterable[_Union[ObjectPose, _Mapping]]] = ..., eef_position: _Optional[_Union[Vec3, _Mapping]] = ..., task_success: _Optional[bool] = ..., table_contacts: _Optional[_Iterable[str]] = ..., eef_in_workspace: _Optional[bool] = ..., workspace_violation_steps: _Optional[int] = ..., table_contact_steps: _Optional[int] = ..., steps: _Optional[int] = ..., task_success_time: _Optional[float] = ...) -> None: ...

class Vec3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class ObjectPose(_message.Message):
    __slots__ = ("name", "position", "qw", "qx", "qy", "qz")
    NAME_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    QW_FIELD_NUMBER: _ClassVar[int]
    QX_FIELD_NUMBER: _ClassVar[int]
    QY_FIELD_NUMBER: _ClassVar[int]
    QZ_FIELD_NUMBER: _ClassVar[int]
    name: str
    position: Vec3
    qw: float
    qx: float
    qy: float
    qz: float
    def __init__(self, name: _Optional[str] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., qw: _Optional[float] = ..., qx: _Optional[float] = ..., qy: _Optional[float] = ..., qz: _Optional[float] = ...) -> None: ...

class Shape(_message.Message):
    __slots__ = ("name", "kind", "x", "y", "yaw", "half_x", "half_y", "radius", "moving")
    class Kind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        KIND_UNSPECIFIED: _ClassVar[Shape.Kind]
        BOX: _ClassVar[Shape.Kind]
        CYLINDER: _ClassVar[Shape.Kind]
    KIND_UNSPECIFIED: Shape.Kind
    BOX: Shape.Kind
    CYLINDER: Shape.Kind
    NAME_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    YAW_FIELD_NUMBER: _ClassVar[int]
    HALF_X_FIELD_NUMBER: _ClassVar[int]
    HALF_Y_FIELD_NUMBER: _ClassVar[int]
    RADIUS_FIELD_NUMBER: _ClassVar[int]
    MOVING_FIELD_NUMBER: _ClassVar[int]
    name: str
    kind: Shape.Kind
    x: float
    y: float
    yaw: float
    half_x: float
    half_y: float
    radius: float
    moving: bool
    def __init__(self, name: _Optional[str] = ..., kind: _Optional[_Union[Shape.Kind, str]] = ..., x: _Optional[float] = ..., y: _Optional[float] = ..., yaw: _Optional[float] = ..., half_x: _Optional[float] = ..., half_y: _Optional[float] = ..., radius: _Optional[float] = ..., moving: _Optional[bool] = ...) -> None: ...

class GetArenaRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Arena(_message.Message):
    __slots__ = ("scenario", "seed", "episode_id", "half_x", "half_y", "walls", "obstacles", "target", "start", "robot_radius", "time_limit_s", "control_period_s", "arm_scene")
    SCENARIO_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    HALF_X_FIELD_NUMBER: _ClassVar[int]
    HALF_Y_FIELD_NUMBER: _ClassVar[int]
    WALLS_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    ROBOT_RADIUS_FIELD_NUMBER: _ClassVar[int]
    TIME_LIMIT_S_FIELD_NUMBER: _ClassVar[int]
    CONTROL_PERIOD_S_FIELD_NUMBER: _ClassVar[int]
    ARM_SCENE_FIELD_NUMBER: _ClassVar[int]
    scenario: str
    seed: int
    episode_id: str
    half_x: float
    half_y: float
    walls: _containers.RepeatedCompositeFieldContainer[Shape]
    obstacles: _containers.RepeatedCompositeFieldContainer[Shape]
    target: Shape
    start: Pose2D
    robot_radius: float
    time_limit_s: float
    control_period_s: float
    arm_scene: ArmScene
    def __init__(self, scenario: _Optional[str] = ..., seed: _Optional[int] = ..., episode_id: _Optional[str] = ..., half_x: _Optional[float] = ..., half_y: _Optional[float] = ..., walls: _Optional[_Iterable[_Union[Shape, _Mapping]]] = ..., obstacles: _Optional[_Iterable[_Union[Shape, _Mapping]]] = ..., target: _Optional[_Union[Shape, _Mapping]] = ..., start: _Optional[_Union[Pose2D, _Mapping]] = ..., robot_radius: _Optional[float] = ..., time_limit_s: _Optional[float] = ..., control_period_s: _Optional[float] = ..., arm_scene: _Optional[_Union[ArmScene, _Mapping]] = ...) -> None: ...

class Box3(_message.Message):
    __slots__ = ("name", "low", "high")
    NAME_FIELD_NUMBER: _ClassVar[int]
    LOW_FIELD_NUMBER: _ClassVar[int]
    HIGH_FIELD_NUMBER: _ClassVar[int]
    name: str
    low: Vec3
    high: Vec3
    def __init__(self, name: _Optional[str] = ..., low: _Optional[_Union[Vec3, _Mapping]] = ..., high: _Optional[_Union[Vec3, _Mapping]] = ...) -> None: ...

class ArmScene(_message.Message):
    __slots__ = ("supports", "workspace", "robot_base")
    SUPPORTS_FIELD_NUMBER: _ClassVar[int]
    WORKSPACE_FIELD_NUMBER: _ClassVar[int]
    ROBOT_BASE_FIELD_NUMBER: _ClassVar[int]
    supports: _containers.RepeatedCompositeFieldContainer[Box3]
    workspace: Box3
    robot_base: Vec3
    def __init__(self, supports: _Optional[_Iterable[_Union[Box3, _Mapping]]] = ..., workspace: _Optional[_Union[Box3, _Mapping]] = ..., robot_base: _Optional[_Union[Vec3, _Mapping]] = ...) -> None: ...
