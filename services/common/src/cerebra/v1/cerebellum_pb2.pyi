from cerebra.v1 import sim_pb2 as _sim_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class TaskState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TASK_STATE_UNSPECIFIED: _ClassVar[TaskState]
    TASK_ACCEPTED: _ClassVar[TaskState]
    TASK_RUNNING: _ClassVar[TaskState]
    TASK_SUCCEEDED: _ClassVar[TaskState]
    TASK_FAILED: _ClassVar[TaskState]
    TASK_CANCELLED: _ClassVar[TaskState]
    TASK_INTERRUPTED: _ClassVar[TaskState]

class DecisionSource(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DECISION_SOURCE_UNSPECIFIED: _ClassVar[DecisionSource]
    STOP: _ClassVar[DecisionSource]
    HARD_AVOID: _ClassVar[DecisionSource]
    SAFETY_SLOWDOWN: _ClassVar[DecisionSource]
    BRAIN: _ClassVar[DecisionSource]
    FALLBACK: _ClassVar[DecisionSource]
TASK_STATE_UNSPECIFIED: TaskState
TASK_ACCEPTED: TaskState
TASK_RUNNING: TaskState
TASK_SUCCEEDED: TaskState
TASK_FAILED: TaskState
TASK_CANCELLED: TaskState
TASK_INTERRUPTED: TaskState
DECISION_SOURCE_UNSPECIFIED: DecisionSource
STOP: DecisionSource
HARD_AVOID: DecisionSource
SAFETY_SLOWDOWN: DecisionSource
BRAIN: DecisionSource
FALLBACK: DecisionSource

class SetInstructionRequest(_message.Message):
    __slots__ = ("text", "id", "time_limit_s")
    TEXT_FIELD_NUMBER: _ClassVar[int]
    ID_FIELD_NUMBER: _ClassVar[int]
    TIME_LIMIT_S_FIELD_NUMBER: _ClassVar[int]
    text: str
    id: str
    time_limit_s: float
    def __init__(self, text: _Optional[str] = ..., id: _Optional[str] = ..., time_limit_s: _Optional[float] = ...) -> None: ...

class StopRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class InstructionAck(_message.Message):
    __slots__ = ("id", "text", "accepted_at", "task")
    ID_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    ACCEPTED_AT_FIELD_NUMBER: _ClassVar[int]
    TASK_FIELD_NUMBER: _ClassVar[int]
    id: str
    text: str
    accepted_at: float
    task: Task
    def __init__(self, id: _Optional[str] = ..., text: _Optional[str] = ..., accepted_at: _Optional[float] = ..., task: _Optional[_Union[Task, _Mapping]] = ...) -> None: ...

class TaskFeedback(_message.Message):
    __slots__ = ("source", "distance_m", "brain_progress", "ticks")
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    BRAIN_PROGRESS_FIELD_NUMBER: _ClassVar[int]
    TICKS_FIELD_NUMBER: _ClassVar[int]
    source: DecisionSource
    distance_m: float
    brain_progress: str
    ticks: int
    def __init__(self, source: _Optional[_Union[DecisionSource, str]] = ..., distance_m: _Optional[float] = ..., brain_progress: _Optional[str] = ..., ticks: _Optional[int] = ...) -> None: ...

class Task(_message.Message):
    __slots__ = ("id", "text", "state", "reason", "done_by", "accepted_at", "started_at", "ended_at", "elapsed_s", "time_limit_s", "feedback")
    ID_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    DONE_BY_FIELD_NUMBER: _ClassVar[int]
    ACCEPTED_AT_FIELD_NUMBER: _ClassVar[int]
    STARTED_AT_FIELD_NUMBER: _ClassVar[int]
    ENDED_AT_FIELD_NUMBER: _ClassVar[int]
    ELAPSED_S_FIELD_NUMBER: _ClassVar[int]
    TIME_LIMIT_S_FIELD_NUMBER: _ClassVar[int]
    FEEDBACK_FIELD_NUMBER: _ClassVar[int]
    id: str
    text: str
    state: TaskState
    reason: str
    done_by: str
    accepted_at: float
    started_at: float
    ended_at: float
    elapsed_s: float
    time_limit_s: float
    feedback: TaskFeedback
    def __init__(self, id: _Optional[str] = ..., text: _Optional[str] = ..., state: _Optional[_Union[TaskState, str]] = ..., reason: _Optional[str] = ..., done_by: _Optional[str] = ..., accepted_at: _Optional[float] = ..., started_at: _Optional[float] = ..., ended_at: _Optional[float] = ..., elapsed_s: _Optional[float] = ..., time_limit_s: _Optional[float] = ..., feedback: _Optional[_Union[TaskFeedback, _Mapping]] = ...) -> None: ...

class GetTaskRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class ListTasksRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class TaskList(_message.Message):
    __slots__ = ("tasks",)
    TASKS_FIELD_NUMBER: _ClassVar[int]
    tasks: _containers.RepeatedCompositeFieldContainer[Task]
    def __init__(self, tasks: _Optional[_Iterable[_Union[Task, _Mapping]]] = ...) -> None: ...

class LidarMinima(_message.Message):
    __slots__ = ("front_min_m", "left_min_m", "right_min_m", "global_min_m", "obstacle_front")
    FRONT_MIN_M_FIELD_NUMBER: _ClassVar[int]
    LEFT_MIN_M_FIELD_NUMBER: _ClassVar[int]
    RIGHT_MIN_M_FIELD_NUMBER: _ClassVar[int]
    GLOBAL_MIN_M_FIELD_NUMBER: _ClassVar[int]
    OBSTACLE_FRONT_FIELD_NUMBER: _ClassVar[int]
    front_min_m: float
    left_min_m: float
    right_min_m: float
    global_min_m: float
    obstacle_front: bool
    def __init__(self, front_min_m: _Optional[float] = ..., left_min_m: _Optional[float] = ..., right_min_m: _Optional[float] = ..., global_min_m: _Optional[float] = ..., obstacle_front: _Optional[bool] = ...) -> None: ...

class LoopTiming(_message.Message):
    __slots__ = ("control_hz", "last_period_ms", "last_compute_ms", "overruns", "ticks")
    CONTROL_HZ_FIELD_NUMBER: _ClassVar[int]
    LAST_PERIOD_MS_FIELD_NUMBER: _ClassVar[int]
    LAST_COMPUTE_MS_FIELD_NUMBER: _ClassVar[int]
    OVERRUNS_FIELD_NUMBER: _ClassVar[int]
    TICKS_FIELD_NUMBER: _ClassVar[int]
    control_hz: float
    last_period_ms: float
    last_compute_ms: float
    overruns: int
    ticks: int
    def __init__(self, control_hz: _Optional[float] = ..., last_period_ms: _Optional[float] = ..., last_compute_ms: _Optional[float] = ..., overruns: _Optional[int] = ..., ticks: _Optional[int] = ...) -> None: ...

class Status(_message.Message):
    __slots__ = ("instruction", "instruction_id", "instruction_set_at", "last_twist", "source", "brain_latency_ms", "brain_action_age_s", "last_brain_error", "lidar", "loop", "sim_connected", "observation_age_s", "episode_id", "sim_time", "brain_model", "queued_actions", "brain_requests", "brain_failures", "lockstep", "brain_outcomes", "robot_kind", "last_action", "interventions", "state", "task")
    class BrainOutcomesEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    class InterventionsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    INSTRUCTION_FIELD_NUMBER: _ClassVar[int]
    INSTRUCTION_ID_FIELD_NUMBER: _ClassVar[int]
    INSTRUCTION_SET_AT_FIELD_NUMBER: _ClassVar[int]
    LAST_TWIST_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    BRAIN_LATENCY_MS_FIELD_NUMBER: _ClassVar[int]
    BRAIN_ACTION_AGE_S_FIELD_NUMBER: _ClassVar[int]
    LAST_BRAIN_ERROR_FIELD_NUMBER: _ClassVar[int]
    LIDAR_FIELD_NUMBER: _ClassVar[int]
    LOOP_FIELD_NUMBER: _ClassVar[int]
    SIM_CONNECTED_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_AGE_S_FIELD_NUMBER: _ClassVar[int]
    EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    BRAIN_MODEL_FIELD_NUMBER: _ClassVar[int]
    QUEUED_ACTIONS_FIELD_NUMBER: _ClassVar[int]
    BRAIN_REQUESTS_FIELD_NUMBER: _ClassVar[int]
    BRAIN_FAILURES_FIELD_NUMBER: _ClassVar[int]
    LOCKSTEP_FIELD_NUMBER: _ClassVar[int]
    BRAIN_OUTCOMES_FIELD_NUMBER: _ClassVar[int]
    ROBOT_KIND_FIELD_NUMBER: _ClassVar[int]
    LAST_ACTION_FIELD_NUMBER: _ClassVar[int]
    INTERVENTIONS_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    TASK_FIELD_NUMBER: _ClassVar[int]
    instruction: str
    instruction_id: str
    instruction_set_at: float
    last_twist: _sim_pb2.Twist
    source: DecisionSource
    brain_latency_ms: float
    brain_action_age_s: float
    last_brain_error: str
    lidar: LidarMinima
    loop: LoopTiming
    sim_connected: bool
    observation_age_s: float
    episode_id: str
    sim_time: float
    brain_model: str
    queued_actions: int
    brain_requests: int
    brain_failures: int
    lockstep: bool
    brain_outcomes: _containers.ScalarMap[str, int]
    robot_kind: str
    last_action: _containers.RepeatedScalarFieldContainer[float]
    interventions: _containers.ScalarMap[str, int]
    state: _sim_pb2.StateVector
    task: Task
    def __init__(self, instruction: _Optional[str] = ..., instruction_id: _Optional[str] = ..., instruction_set_at: _Optional[float] = ..., last_twist: _Optional[_Union[_sim_pb2.Twist, _Mapping]] = ..., source: _Optional[_Union[DecisionSource, str]] = ..., brain_latency_ms: _Optional[float] = ..., brain_action_age_s: _Optional[float] = ..., last_brain_error: _Optional[str] = ..., lidar: _Optional[_Union[LidarMinima, _Mapping]] = ..., loop: _Optional[_Union[LoopTiming, _Mapping]] = ..., sim_connected: _Optional[bool] = ..., observation_age_s: _Optional[float] = ..., episode_id: _Optional[str] = ..., sim_time: _Optional[float] = ..., brain_model: _Optional[str] = ..., queued_actions: _Optional[int] = ..., brain_requests: _Optional[int] = ..., brain_failures: _Optional[int] = ..., lockstep: _Optional[bool] = ..., brain_outcomes: _Optional[_Mapping[str, int]] = ..., robot_kind: _Optional[str] = ..., last_action: _Optional[_Iterable[float]] = ..., interventions: _Optional[_Mapping[str, int]] = ..., state: _Optional[_Union[_sim_pb2.StateVector, _Mapping]] = ..., task: _Optional[_Union[Task, _Mapping]] = ...) -> None: ...

class GetStatusRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class WatchStatusRequest(_message.Message):
    __slots__ = ("min_interval_s",)
    MIN_INTERVAL_S_FIELD_NUMBER: _ClassVar[int]
    min_interval_s: float
    def __init__(self, min_interval_s: _Optional[float] = ...) -> None: ...

class GetBrainDebugRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class BrainDebug(_message.Message):
    __slots__ = ("json", "episode_id", "sim_time")
    JSON_FIELD_NUMBER: _ClassVar[int]
    EPISODE_ID_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    json: str
    episode_id: str
    sim_time: float
    def __init__(self, json: _Optional[str] = ..., episode_id: _Optional[str] = ..., sim_time: _Optional[float] = ...) -> None: ...
