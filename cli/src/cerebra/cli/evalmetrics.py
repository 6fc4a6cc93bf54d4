"""Scoring of evaluation episodes from recorded traces (pure: no gRPC, no processes).

`cerebra eval` records, per episode, every observation's odometry (the sim's odometry is
the true pose), every cerebellum tick's decision source, brain latencies and the sim's
collision list, then scores it here. The end of an episode is decided on sim time from
those per-step records, never from when a poll happened to look, so lockstep runs give
the same numbers every time.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

from cerebra.common.sources import SOURCE_NAMES

# CONTRACTS.md: at rest = |v| < 0.02 m/s and |omega| < 0.05 rad/s.
REST_V = 0.02
REST_OMEGA = 0.05
# A contact with a moving obstacle is the robot's doing when the robot closed in on it faster than
# this (m/s, along the contact normal) and at least as fast as the obstacle closed in on the robot;
# see docs/CONTRACTS.md "Eval: who caused a contact". Walls and fixed obstacles cannot hit a robot.
CAUSED_SPEED = 0.02
# The brain's own "done" (the task contract) agrees with the ground truth when it comes by the episode's end
# plus this much sim time (the robot must come to rest before the ground truth counts it as arrived, and the
# cerebellum stops it on the done; the eval waits this long after an arrival for the brain to say so).
DONE_GRACE_S = 3.0

Vec = tuple[float, float]



@dataclass
class Sample:
    """One observation's odometry (world frame)."""

    t: float
    x: float
    y: float
    yaw: float
    v: float
    omega: float


@dataclass
class Tick:
    """One cerebellum control tick: sim time of the observation it used and its decision source."""

    t: float
    source: str


@dataclass
class Contact:
    """A collision onset with the physics state of the step it began in (sim Collision message)."""

    t: float
    with_: str
    moving: bool = False
    robot_v: Vec = (0.0, 0.0)  # world frame, m/s
    other_v: Vec = (0.0, 0.0)
    normal: Vec = (0.0, 0.0)  # unit, from the robot toward the other body


@dataclass
class Trace:
    """Everything recorded during one episode."""

    scenario: str
    seed: int
    episode_id: str
    target_x: float
    target_y: float
    target_radius: float
    reach: float
    time_limit_s: float
    shortest_path_m: float
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    samples: list[Sample] = field(default_factory=list)
    contacts: list[Contact] = field(default_factory=list)
    ticks: list[Tick] = field(default_factory=list)
    brain_latencies_ms: list[tuple[float, float]] = field(default_factory=list)  # (sim time, ms)
    brain_outcomes: list[tuple[float, dict[str, int]]] = field(default_factory=list)  # (sim time, new outcomes)
    brain_done: tuple[float, str] | None = None   # (sim time, reason) the task first showed the brain's done


@dataclass
class EpisodeResult:
    """One row of `--json`: outcome and metrics of an episode."""

    scenario: str
    seed: int
    episode_id: str
    outcome: str  # success | collision | timeout
    success: bool
    sim_s: float  # sim time at the end of the episode
    time_to_goal_s: float | None
    path_length_m: float
    shortest_path_m: float
    spl: float
    collisions: int
    collisions_caused: int
    contacts_by_moving_obstacle: int  # hit while the robot was still or backing away
    collided_with: list[str]
    final_distance_m: float
    ticks: int
    sources: dict[str, int]
    brain_calls: int
    brain_latency_ms: list[float]
    brain_requests: int  # every brain request, whatever its outcome
    brain_failures: dict[str, int]  # outcome ("http_502", "timeout", ...) -> count; "ok" is not a failure
    start: tuple[float, float, float]
    target: tuple[float, float]
    trajectory: list[tuple[float, float]]
    # The brain's own done (the task contract) beside the ground truth: said by the end + DONE_GRACE_S?
    brain_done: bool = False
    done_t: float | None = None
    done_reason: str | None = None

    @property
    def done_agrees(self) -> bool:
        return self.brain_done == self.success

    def row(self, with_trajectory: bool = True) -> dict:
        d = asdict(self)
        if not with_trajectory:
            d.pop("trajectory")
        return d


def distance_to_target(trace: Trace, s: Sample) -> float:
    """Robot centre to the cylinder's surface, m."""
    return max(math.hypot(s.x - trace.target_x, s.y - trace.target_y) - trace.target_radius, 0.0)


def is_reached(trace: Trace, s: Sample) -> bool:
    return distance_to_target(trace, s) <= trace.reach and abs(s.v) < REST_V and abs(s.omega) < REST_OMEGA


def spl_term(success: bool, shortest: float, actual: float) -> float:
    """SPL contribution of one episode: S * l / max(p, l) (Anderson et al. 2018)."""
    if not success or not math.isfinite(shortest):
        return 0.0
    if shortest <= 0.0:
        return 1.0
    return shortest / max(actual, shortest)


def end_of_episode(trace: Trace) -> tuple[str, float]:
    """(outcome, sim time) of the episode's end: first of reached, first contact, time limit."""
    t_contact = min((c.t for c in trace.contacts), default=math.inf)
    for s in trace.samples:
        if s.t > trace.time_limit_s + 1e-9:
            break
        if t_contact <= s.t:
            return "collision", t_contact
        if is_reached(trace, s):
            return "success", s.t
    if t_contact <= trace.time_limit_s:
        return "collision", t_contact
    return "timeout", trace.time_limit_s


def robot_caused(robot_v: Vec, other_v: Vec, normal: Vec) -> bool:
    """Did the robot drive into the other body? robot_closing = robot_v . n, other_closing = -(other_v . n);
    yes iff robot_closing > CAUSED_SPEED and robot_closing >= other_closing."""
    robot_closing = robot_v[0] * normal[0] + robot_v[1] * normal[1]
    other_closing = -(other_v[0] * normal[0] + other_v[1] * normal[1])
    return robot_closing > CAUSED_SPEED and robot_closing >= other_closing


def collision_caused(contact: Contact) -> bool:
    """A contact the robot caused: it touched something static, or it drove into a moving obstacle."""
    return not contact.moving or robot_caused(contact.robot_v, contact.other_v, contact.normal)


def brain_counts(outcomes: Sequence[tuple[float, dict[str, int]]], t_end: float) -> tuple[int, dict[str, int]]:
    """(requests, failures by outcome) of the brain requests seen before the end of the episode."""
    total: Counter[str] = Counter()
    for t, new in outcomes:
        if t < t_end - 1e-9:
            total.update(new)
    failures = {k: total[k] for k in sorted(total) if k != "ok" and total[k]}
    return sum(total.values()), failures


def score(trace: Trace) -> EpisodeResult:
    """Score one episode from its trace."""
    outcome, t_end = end_of_episode(trace)
    kept = [s for s in trace.samples if s.t <= t_end + 1e-9]
    length = sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(kept, kept[1:], strict=False))
    success = outcome == "success"
    contacts = [c for c in trace.contacts if c.t <= t_end + 1e-9]
    # A tick on the observation at time t commands the motion after t: count those before the end.
    ticks = [k for k in trace.ticks if k.t < t_end - 1e-9]
    sources = Counter(k.source for k in ticks)
    lat = [ms for t, ms in trace.brain_latencies_ms if t < t_end - 1e-9]
    final = distance_to_target(trace, kept[-1]) if kept else math.nan
    requests, failures = brain_counts(trace.brain_outcomes, t_end)
    done = trace.brain_done if trace.brain_done is not None and trace.brain_done[0] <= t_end + DONE_GRACE_S else None
    return EpisodeResult(
        scenario=trace.scenario, seed=trace.seed, episode_id=trace.episode_id, outcome=outcome, success=success,
        sim_s=round(t_end, 6), time_to_goal_s=round(t_end, 6) if success else None,
        path_length_m=round(length, 4), shortest_path_m=round(trace.shortest_path_m, 4),
        spl=round(spl_term(success, trace.shortest_path_m, length), 4), collisions=len(contacts),
        collisions_caused=sum(collision_caused(c) for c in contacts),
        contacts_by_moving_obstacle=sum(not collision_caused(c) for c in contacts),
        collided_with=[c.with_ for c in contacts], final_distance_m=round(final, 4), ticks=len(ticks),
        sources={k: sources[k] for k in sorted(sources)}, brain_calls=len(lat), brain_latency_ms=lat,
        brain_requests=requests, brain_failures=failures,
        start=trace.start, target=(trace.target_x, trace.target_y),
        trajectory=[(round(s.x, 4), round(s.y, 4)) for s in kept],
        brain_done=done is not None, done_t=round(done[0], 6) if done else None, done_reason=done[1] if done else None)


def done_figures(results: Sequence[EpisodeResult]) -> dict:
    """The brain's done against the ground-truth success: precision (of the episodes it said done, the share
    that succeeded), recall (of the successes, the share it said done for), and agreement (episodes where
    done == success). A done in an episode that did not succeed is a false done: the brain stopped short."""
    said = [r for r in results if r.brain_done]
    successes = [r for r in results if r.success]
    true_done = sum(1 for r in said if r.success)
    return {"said": len(said), "true": true_done, "false": len(said) - true_done,
            "missed": len(successes) - true_done,
            "precision": round(true_done / len(said), 4) if said else None,
            "recall": round(true_done / len(successes), 4) if successes else None,
            "agree": sum(1 for r in results if r.done_agrees)}


def percentile(values: Sequence[float], q: float) -> float | None:
    """Linear-interpolated percentile (like numpy's default); None for no values."""
    if not values:
        return None
    xs = sorted(values)
    k = (len(xs) - 1) * q / 100.0
    lo, hi = math.floor(k), math.ceil(k)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def summarize(results: Sequence[EpisodeResult]) -> dict:
    """The figures of the last JSON line (without run facts such as wall time)."""
    n = len(results)
    successes = [r for r in results if r.success]
    sources: Counter[str] = Counter()
    for r in results:
        sources.update(r.sources)
    total_ticks = sum(sources.values())
    latencies = [ms for r in results for ms in r.brain_latency_ms]
    failures: Counter[str] = Counter()
    for r in results:
        failures.update(r.brain_failures)
    collisions = sum(r.collisions for r in results)
    p50, p95 = percentile(latencies, 50), percentile(latencies, 95)
    return {
        "episodes": n,
        "success_rate": round(len(successes) / n, 4) if n else 0.0,
        "collisions": collisions,
        "collisions_per_episode": round(collisions / n, 4) if n else 0.0,
        "collisions_robot_caused": sum(r.collisions_caused for r in results),
        "contacts_by_moving_obstacle": sum(r.contacts_by_moving_obstacle for r in results),
        "collision_episodes": sum(1 for r in results if r.outcome == "collision"),
        "timeouts": sum(1 for r in results if r.outcome == "timeout"),
        "spl": round(sum(r.spl for r in results) / n, 4) if n else 0.0,
        "mean_time_to_goal_s": round(sum(r.time_to_goal_s or 0.0 for r in successes) / len(successes), 3)
        if successes else None,
        "brain_latency_ms_p50": round(p50, 2) if p50 is not None else None,
        "brain_latency_ms_p95": round(p95, 2) if p95 is not None else None,
        "brain_calls": len(latencies),
        "brain_requests": sum(r.brain_requests for r in results),
        "brain_failures": {k: failures[k] for k in sorted(failures)},
        "decision_share": {k: round(sources[k] / total_ticks, 4) for k in SOURCE_NAMES if sources[k]}
        if total_ticks else {},
        "sim_s": round(sum(r.sim_s for r in results), 3),
        "done": done_figures(results),
    }
