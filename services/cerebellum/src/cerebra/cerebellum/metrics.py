"""Prometheus metrics of the cerebellum, on a registry of its own (tests run several loops in one process)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from cerebra.common.metrics import LATENCY_BUCKETS_S
from cerebra.common.sources import SOURCE_NAMES

from .armsafety import ARM_INTERVENTIONS
from .brain import OK, known_outcomes
from .control import INTERVENTIONS
from .tasks import OUTCOMES as TASK_OUTCOMES

NO_FRAME, STALE_FRAME = "no_frame", "stale_frame"   # why a due brain request was not sent
SKIP_REASONS = (NO_FRAME, STALE_FRAME)

_TICK_BUCKETS_S = (0.05, 0.08, 0.09, 0.095, 0.098, 0.099, 0.1, 0.101, 0.102, 0.105, 0.11, 0.12, 0.15, 0.2, 0.5, 1.0)
_TASK_BUCKETS_S = (1.0, 2.5, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0)
_COMPUTE_BUCKETS_S = (0.0001, 0.00025, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.025, 0.05, 0.1)


class Metrics:
    def __init__(self, registry: CollectorRegistry | None = None):
        r = self.registry = registry or CollectorRegistry()
        p = "cerebra_cerebellum_"
        self.tick_period = Histogram(p + "tick_period_seconds", "Time between control tick starts",
                                     buckets=_TICK_BUCKETS_S, registry=r)
        self.tick_compute = Histogram(p + "tick_compute_seconds", "Compute time of one control tick (twist sent)",
                                      buckets=_COMPUTE_BUCKETS_S, registry=r)
        self.obs_to_twist = Histogram(p + "obs_to_twist_seconds", "Observation received -> twist sent",
                                      buckets=_COMPUTE_BUCKETS_S + (0.25, 0.5), registry=r)
        self.twist_ack = Histogram(p + "twist_ack_seconds", "SendTwist started -> acknowledged by the sim (realtime)",
                                   buckets=_COMPUTE_BUCKETS_S + (0.25, 0.5), registry=r)
        self.decisions = Counter(p + "decisions_total", "Control ticks by decision source", ["source"], registry=r)
        self.tick_overruns = Counter(p + "tick_overruns_total", "Ticks whose period exceeded 1.5x nominal",
                                     registry=r)
        self.brain_latency = Histogram(p + "brain_request_seconds", "Brain POST /act latency (successful)",
                                       buckets=LATENCY_BUCKETS_S, registry=r)
        self.brain_requests = Counter(p + "brain_requests_total", "Finished brain requests by outcome", ["outcome"],
                                      registry=r)
        self.brain_failures = Counter(p + "brain_failures_total", "Failed brain requests by reason (every outcome but ok)",
                                      ["reason"], registry=r)
        self.brain_resets = Counter(p + "brain_resets_total", "POST /reset sent to the brain (new episode or instruction)",
                                    registry=r)
        self.brain_skipped = Counter(p + "brain_requests_skipped_total", "Due brain requests not sent, by reason",
                                     ["reason"], registry=r)
        self.action_age = Gauge(p + "brain_action_age_seconds", "Age of the brain action in use (-1 = none)",
                                registry=r)
        self.queued_actions = Gauge(p + "brain_queued_actions", "Brain chunk actions still queued", registry=r)
        self.front_clearance = Gauge(p + "front_clearance_meters", "Lidar minimum in the front sector", registry=r)
        self.safety = Counter(p + "safety_interventions_total",
                              f"Safety interventions by kind ({", ".join(INTERVENTIONS)})", ["kind"],
                              registry=r)
        self.obs_age = Gauge(p + "observation_age_seconds", "Age of the latest observation at the tick (-1 = none)",
                             registry=r)
        self.sim_connected = Gauge(p + "sim_connected", "1 while the observation stream is up", registry=r)
        self.sim_reconnects = Counter(p + "sim_reconnects_total", "Observation stream (re)connections", registry=r)
        self.twist_errors = Counter(p + "twist_send_errors_total", "SendTwist calls that failed", registry=r)
        self.arm_interventions = Counter(p + "arm_interventions_total", "Arm safety interventions by kind "
                                         f"({', '.join(ARM_INTERVENTIONS)})", ["kind"], registry=r)
        self.instruction_active = Gauge(p + "instruction_active", "1 while an instruction is set", registry=r)
        self.tasks = Counter(p + "tasks_total", "Tasks ended, by outcome (succeeded, failed, cancelled, interrupted)",
                             ["outcome"], registry=r)
        self.task_duration = Histogram(p + "task_duration_seconds", "Loop-clock time from a task's first tick to its "
                                       "end, by outcome", ["outcome"], buckets=_TASK_BUCKETS_S, registry=r)
        self.task_active = Gauge(p + "task_active", "1 while a task is accepted or running", registry=r)
        self.task_elapsed = Gauge(p + "task_elapsed_seconds", "Loop-clock seconds the current task has run "
                                  "(0 when none is active)", registry=r)
        self._start_label_sets()
        self.action_age.set(-1)
        self.obs_age.set(-1)

    def start_arm(self) -> None:
        """The arm's intervention kinds exported at 0 (only the arm's loop has them)."""
        for kind in ARM_INTERVENTIONS:
            self.arm_interventions.labels(kind)

    def _start_label_sets(self) -> None:
        """Every known label set exported at 0 from the start, so `increase()` sees the first event."""
        for source in SOURCE_NAMES:
            self.decisions.labels(source)
        for kind in INTERVENTIONS:
            self.safety.labels(kind)
        for outcome in known_outcomes():
            self.brain_requests.labels(outcome)
            if outcome != OK:
                self.brain_failures.labels(outcome)
        for outcome in TASK_OUTCOMES:
            self.tasks.labels(outcome)
            self.task_duration.labels(outcome)
        for reason in SKIP_REASONS:
            self.brain_skipped.labels(reason)
