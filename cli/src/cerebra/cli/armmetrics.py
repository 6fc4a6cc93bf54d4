"""Scoring of the arm's eval episodes (pure: no gRPC, no processes).

`cerebra eval --scenario lift|stack|pick_place_can` records, per episode, every observation's
end-effector position and table contacts (StreamObservations), the cerebellum's cumulative
counters after every tick (WatchStatus) and the sim's first success time (GroundTruth), then
scores it here. Everything is counted up to the episode's end in sim time (the first success,
else the time limit), never up to when a poll looked, so lockstep runs give the same numbers.
See docs/CONTRACTS.md, "Eval: the arm".
"""

from __future__ import annotations

import statistics
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from cerebra.common.arm import ARM, Box

EPS_S = 1e-6
OK = "ok"  # the brain outcome that is not a failure


@dataclass(frozen=True)
class Step:
    """The state one control step ended in (one observation after the reset's)."""

    t: float
    in_workspace: bool
    table_links: tuple[str, ...] = ()  # the links (fingers aside) on the table or a bin
    eef: tuple[float, float, float] | None = None   # the end effector's position (None: the state has none)

    def within(self, workspace: Box) -> Step:
        """This step judged against the episode's own workspace (the scene's, from the arena)."""
        return self if self.eef is None else replace(self, in_workspace=workspace.contains(self.eef))

    @property
    def touching_table(self) -> bool:
        return bool(self.table_links)


@dataclass(frozen=True)
class TickCounts:
    """The cerebellum's cumulative counters after one tick (Status), and the sim time it used."""

    t: float
    instruction_id: str
    interventions: dict[str, int] = field(default_factory=dict)
    outcomes: dict[str, int] = field(default_factory=dict)


@dataclass
class ArmEpisodeResult:
    scenario: str
    seed: int
    episode_id: str
    time_limit_s: float
    success: bool
    sim_s: float                      # sim time the episode ended at (first success, else the limit)
    steps: int                        # control steps up to the end
    steps_to_success: int | None
    workspace_violation_steps: int
    table_contact_steps: int
    interventions: dict[str, int] = field(default_factory=dict)
    brain_requests: int = 0
    brain_failures: dict[str, int] = field(default_factory=dict)
    table_contact_links: list[str] = field(default_factory=list)  # every link seen on the table

    @property
    def outcome(self) -> str:
        return "success" if self.success else "time limit"

    def row(self) -> dict[str, object]:
        return {**asdict(self), "outcome": self.outcome}


def eef_position(names: Sequence[str], values: Sequence[float]) -> tuple[float, float, float] | None:
    """The end effector's position in an observation's state (RobotSpec.state_names), or None."""
    by_name = dict(zip(names, values, strict=False))
    try:
        return (by_name["eef_x"], by_name["eef_y"], by_name["eef_z"])
    except KeyError:
        return None


def eef_in_workspace(names: Sequence[str], values: Sequence[float], workspace: Box) -> bool:
    """Whether an observation's state puts the end effector inside `workspace` (no position: nothing to count)."""
    p = eef_position(names, values)
    return p is None or workspace.contains(p)


def workspace_of(arena: Any) -> Box:
    """The scene's workspace an Arena carries (the sim's, per scenario)."""
    w = arena.arm_scene.workspace
    return Box((w.low.x, w.low.y, w.low.z), (w.high.x, w.high.y, w.high.z), "workspace")


def counter_diff(before: Mapping[str, int], after: Mapping[str, int]) -> dict[str, int]:
    """What cumulative counters gained between two statuses (nothing for a counter that went back)."""
    return {k: v - before.get(k, 0) for k, v in sorted(after.items()) if v > before.get(k, 0)}


def end_time(success_time: float, limit_s: float) -> tuple[bool, float]:
    """(success, end sim time) from the sim's first success time (-1: none yet) and the time limit."""
    if 0.0 <= success_time <= limit_s + EPS_S:
        return True, success_time
    return False, limit_s


def last_tick_before(ticks: Iterable[TickCounts], instruction_id: str, end_t: float,
                     period_s: float) -> TickCounts | None:
    """The last tick of the instruction whose action led to a step at or before end_t."""
    mine = [k for k in ticks if k.instruction_id == instruction_id and k.t <= end_t - period_s + EPS_S]
    return max(mine, key=lambda k: k.t) if mine else None


def score(scenario: str, seed: int, episode_id: str, limit_s: float, success_time: float, steps: list[Step],
          baseline: TickCounts, last: TickCounts | None, period_s: float = ARM.control_period_s
          ) -> ArmEpisodeResult:
    success, end_t = end_time(success_time, limit_s)
    inside = [s for s in steps if EPS_S < s.t <= end_t + EPS_S]
    end = last or baseline
    outcomes = counter_diff(baseline.outcomes, end.outcomes)
    return ArmEpisodeResult(
        scenario, seed, episode_id, limit_s, success, round(end_t, 6), len(inside),
        round(success_time / period_s) if success else None,
        sum(not s.in_workspace for s in inside), sum(s.touching_table for s in inside),
        counter_diff(baseline.interventions, end.interventions), sum(outcomes.values()),
        {k: v for k, v in outcomes.items() if k != OK}, sorted({n for s in inside for n in s.table_links}))


def _totals(maps: Iterable[Mapping[str, int]]) -> dict[str, int]:
    total: Counter[str] = Counter()
    for m in maps:
        total.update(m)
    return dict(sorted(total.items()))


def summarize(results: list[ArmEpisodeResult]) -> dict[str, object]:
    wins = [r.steps_to_success for r in results if r.steps_to_success is not None]
    return {
        "episodes": len(results),
        "success_rate": round(sum(r.success for r in results) / len(results), 4) if results else 0.0,
        "steps_to_success": statistics.median(wins) if wins else None,
        "interventions": _totals(r.interventions for r in results),
        "brain_requests": sum(r.brain_requests for r in results),
        "brain_failures": _totals(r.brain_failures for r in results),
        "workspace_violations": sum(r.workspace_violation_steps for r in results),
        "table_contacts": sum(r.table_contact_steps for r in results),
        "episodes_with_contact": sum(r.table_contact_steps > 0 for r in results),
    }
