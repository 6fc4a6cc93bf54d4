"""The navigation brain: maps the episode from its own scans, explores, remembers the target, plans, follows.

Per request (sensor_context version 2: full scan + odometry pose, docs/CONTRACTS.md "nav brain"):
fold the scan into the episode's occupancy map; look for the target in the camera image and,
when seen, remember its position in the odometry frame. Then, in order: the target in view
with a clear way to it -> the rule backend's visual servo (it stops at the right distance);
the target remembered -> A* to the ring around it on the inflated map, followed as a chunk;
the first look round not done -> turn in place; else -> the nearest frontier; none left -> the
nearest mapped object the camera has not looked at (nav/unseen.py). Without
version 2 the answer is the rule backend's (said once in the log).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

from cerebra.brain import keywords, vision
from cerebra.brain.backends.rule import STOP_DIST_M, TARGET_RADIUS_M, RulePolicy, arrived, estimate
from cerebra.brain.nav import context, follow, planner
from cerebra.brain.nav.grid import OccupancyMap
from cerebra.brain.nav.search import CostGrid, cost_grid
from cerebra.brain.nav.target import TargetMemory, locate
from cerebra.brain.nav.unseen import HALF_FOV_RAD, VIEW_M, unseen_objects
from cerebra.brain.nav.unseen import give_up as unseen_give_up
from cerebra.brain.policy import Action, Inference, Observation
from cerebra.brain.settings import BrainSettings
from cerebra.common import scan as scan_sectors
from cerebra.common.robot import MOBILE_BASE

log = logging.getLogger("cerebra.brain.nav")

DT_S = 0.1                  # spacing of chunk actions (the cerebellum's tick)
MIN_HORIZON_S = 1.0         # a chunk covers twice the time between requests, within these bounds
MAX_HORIZON_S = 5.0
HANDOVER_M = 1.0            # target seen nearer than this: the servo finishes
LOOK_ROUND_RAD = 2 * math.pi - 1.0   # one turn less the camera's field of view
LOOK_ANG = 1.0              # rad/s while looking round
MAX_DEBUG_PATH = 100
AT_GOAL_M = 0.15            # a path end this near: the goal ring is reached
FACING_RAD = 0.15
CREEP_LIN = 0.08            # m/s toward a target out of sight at the goal ring
TOO_CLOSE_M = MOBILE_BASE.hard_avoid_m   # nearer than this, ahead, the cerebellum turns away: back off
BACK_LIN = -0.08
# A remembered target centre nearer than this is within reach (its radius and 0.1 m of memory error to spare).
STAY_M = TARGET_RADIUS_M + MOBILE_BASE.reach_m - 0.1


@dataclass
class Plan:
    actions: list[Action]
    mode: str
    why: str
    path: list[tuple[float, float]]
    done: str | None = None     # the task contract: the target is reached (the reason), else None


def near_aside(pose: context.Pose, scan: context.FullScan, target: tuple[float, float]) -> bool:
    """The remembered target is within reach and something (it) stands nearer than the hard avoid at its bearing."""
    bearing = follow.wrap(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.yaw)
    return math.dist((pose.x, pose.y), target) < STAY_M and scan.range_at(bearing) < TOO_CLOSE_M


class NavPolicy:
    backend = "nav"
    model = "nav:frontier-astar"
    device = "cpu"
    decode_width = RulePolicy.decode_width
    concurrent = False
    stateless = False      # the map is episode state: one server process only

    def __init__(self, settings: BrainSettings) -> None:
        self.rule = RulePolicy(settings)
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self._warned_v1 = False
        self.instruction = ""
        self.reset()

    def load(self) -> None:
        pass

    def reset(self) -> None:
        self.grid: OccupancyMap | None = None
        self.memory = TargetMemory()
        self.looked = 0.0
        self.last_yaw: float | None = None
        self.last_stamp: float | None = None
        self.interval = MIN_HORIZON_S / 2
        self.seen_bearing = 0.0

    def health(self) -> dict[str, Any]:
        return {"dt_s": DT_S, "horizon_s": [MIN_HORIZON_S, MAX_HORIZON_S], "handover_m": HANDOVER_M}

    def infer(self, obs: Observation) -> Inference:
        if keywords.keyword_action(obs.instruction) is not None:
            return self.rule.infer(obs)
        if obs.instruction != self.instruction:
            self.reset()
            self.instruction = obs.instruction
        nav = context.parse(obs.sensor_context)
        if nav is None:
            if not self._warned_v1:
                log.warning("no sensor_context version 2 (full scan + pose): answering with the rule behaviour")
                self._warned_v1 = True
            return self.rule.infer(obs)
        plan = self.decide(obs, nav)
        log.debug("t=%.1f pose=(%.2f, %.2f, %.2f) target=%s %s: %s", nav.stamp, nav.pose.x, nav.pose.y,
                  nav.pose.yaw, self.memory.position, plan.mode, plan.why)
        acts = [a.clamped(self.max_lin, self.max_ang) for a in plan.actions]
        return Inference(acts, raw=f"{plan.mode}: {plan.why}", action_dt_s=DT_S,
                         extra={"debug": self.debug(nav.pose, plan)}, done=plan.done,
                         progress=f"{plan.mode}: {plan.why}"[:200])

    # -- one decision -----------------------------------------------------------------------
    def _horizon(self, nav: context.NavContext) -> int:
        if self.last_stamp is not None and 0 < nav.stamp - self.last_stamp < 30:
            self.interval = nav.stamp - self.last_stamp
        self.last_stamp = nav.stamp
        horizon = min(MAX_HORIZON_S, max(MIN_HORIZON_S, 2 * self.interval))
        return int(round(horizon / DT_S))

    def decide(self, obs: Observation, nav: context.NavContext) -> Plan:
        pose = nav.pose
        if self.grid is None:
            self.grid = OccupancyMap.around(pose.x, pose.y)
        self.grid.integrate(nav.scan, pose)
        n = self._horizon(nav)
        if self.last_yaw is not None:
            self.looked += abs(follow.wrap(pose.yaw - self.last_yaw))
        self.last_yaw = pose.yaw
        seen = self._look(obs, nav)
        costs = cost_grid(self.grid)
        here = (pose.x, pose.y)
        target = self.memory.position
        if seen is not None and target is not None and (
                seen < HANDOVER_M or planner.line_clear(self.grid, costs, here, target)):
            if seen < TOO_CLOSE_M:
                if abs(self.seen_bearing) < math.radians(scan_sectors.FRONT_DEG):
                    return Plan([Action(BACK_LIN, 0.0)] * n, "servo", f"target {seen:.2f} m: too close, back off",
                                [here])
                # Turning to face it would put it inside the cerebellum's hard avoid, which turns away
                # again (a loop that never rests); this near it is within reach: stay.
                why = f"target {seen:.2f} m to the side: within reach, stay"
                return Plan([Action(0.0, 0.0)] * n, "servo", why, [here], done=why)
            act, why = self.rule.servo(obs)
            return Plan([act] * n, "servo", why, [here, target], done=arrived(why))
        if target is not None and near_aside(pose, nav.scan, target):
            # Facing it would start the cerebellum's hard avoid (as above): within reach, stay.
            why = "target within reach to the side: stay"
            return Plan([Action(0.0, 0.0)] * n, "face_target", why, [here], done=why)
        if target is not None:
            path = planner.path_to_target(self.grid, costs, here, target)
            if path is not None and math.dist(here, path[-1]) > AT_GOAL_M:
                return Plan(follow.follow(path, pose, n, DT_S, follow.Obstacles.from_scan(nav.scan, pose)),
                            "goto_target", f"path {planner.path_length(path):.2f} m", path)
            return self.close_in(pose, nav.scan, target, n)
        side = keywords.search_side(obs.instruction)
        if self.looked < LOOK_ROUND_RAD:
            return Plan([Action(0.0, LOOK_ANG * side)] * n, "look_round", f"turned {self.looked:.1f} rad", [here])
        path = planner.path_to_frontier(self.grid, costs, here)
        if path is not None and len(path) > 1:
            return Plan(follow.follow(path, pose, n, DT_S, follow.Obstacles.from_scan(nav.scan, pose)),
                        "explore", f"frontier {planner.path_length(path):.2f} m away", path)
        return self.inspect(pose, nav.scan, costs, n) or Plan(
            [Action(0.0, LOOK_ANG * side)] * n, "search", "no frontier left, every object looked at: turn", [here])

    def inspect(self, pose: context.Pose, scan: context.FullScan, costs: CostGrid, n: int) -> Plan | None:
        """No frontier left: go and face the nearest object the camera has not looked at (nav/unseen.py)."""
        assert self.grid is not None
        here = (pose.x, pose.y)
        for u in unseen_objects(self.grid, here):
            goal = (u.x, u.y)
            path = planner.path_to_target(self.grid, costs, here, goal)
            if path is not None and math.dist(here, path[-1]) > AT_GOAL_M:
                return Plan(follow.follow(path, pose, n, DT_S, follow.Obstacles.from_scan(scan, pose)),
                            "inspect", f"unseen object {planner.path_length(path):.2f} m away", path)
            bearing = follow.wrap(math.atan2(u.y - pose.y, u.x - pose.x) - pose.yaw)
            if path is not None and abs(bearing) > FACING_RAD:
                return Plan(follow.turn_toward(pose, goal, n, DT_S), "inspect", f"face an unseen object, "
                            f"bearing {bearing:+.2f} rad", [here, goal])
            unseen_give_up(self.grid, u)   # faced (hidden from here) or out of reach
        return None

    @staticmethod
    def close_in(pose: context.Pose, scan: context.FullScan, target: tuple[float, float], n: int) -> Plan:
        """At the goal ring (or with no way there) and the target out of sight: face it, then creep
        toward it until the scan at its bearing says the servo's stop distance."""
        bearing = follow.wrap(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.yaw)
        if abs(bearing) > FACING_RAD:
            return Plan(follow.turn_toward(pose, target, n, DT_S), "face_target", f"bearing {bearing:+.2f} rad",
                        [(pose.x, pose.y), target])
        gap = scan.range_at(bearing) - STOP_DIST_M
        if gap <= 0:
            why = f"remembered target at the stop distance ({scan.range_at(bearing):.2f} m at its bearing)"
            return Plan([Action(0.0, 0.0)] * n, "face_target", why, [(pose.x, pose.y)], done=why)
        k = max(1, min(n, int(gap / (CREEP_LIN * DT_S))))
        acts = [Action(CREEP_LIN, follow.K_ANG * bearing)] * k + [Action(0.0, 0.0)] * (n - k)
        return Plan(acts, "face_target", f"creep {gap:.2f} m", [(pose.x, pose.y), target])

    def _look(self, obs: Observation, nav: context.NavContext) -> float | None:
        """Find the target in the image; remember where it is. Its distance (m) when seen."""
        if obs.image_bgr is None:
            return None
        assert self.grid is not None
        self.grid.mark_viewed(nav.scan, nav.pose, HALF_FOV_RAD, VIEW_M)
        found = vision.find_cylinder(obs.image_bgr)
        if found is None:
            return None
        bearing, dist = estimate(found)
        self.seen_bearing = bearing
        sighting = locate(nav.pose, nav.scan, bearing, dist)
        if sighting is None:
            return None
        self.memory.add(sighting)
        return sighting.dist

    def debug(self, pose: context.Pose, plan: Plan) -> dict[str, Any]:
        assert self.grid is not None
        step = max(1, math.ceil(len(plan.path) / MAX_DEBUG_PATH))
        path = plan.path[::step] + ([plan.path[-1]] if len(plan.path) > 1 and (len(plan.path) - 1) % step else [])
        target = self.memory.position
        return {"map": {**self.grid.meta(), "png_b64": self.grid.png_b64()},
                "path": [[round(x, 3), round(y, 3)] for x, y in path],
                "target": None if target is None else [round(target[0], 3), round(target[1], 3)],
                "pose": [round(pose.x, 3), round(pose.y, 3), round(pose.yaw, 4)], "mode": plan.mode}
