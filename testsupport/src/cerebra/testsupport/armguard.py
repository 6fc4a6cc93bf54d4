"""The arm's safety layer on the real robosuite physics, in one process: attack patterns or the scripted
expert through `armsafety.guard`, counted as `cerebra eval` counts them (the sim's scene workspace, link
contacts with a table or bin, fingers aside), without cameras or gRPC, so many seeds run in minutes.

    python -m cerebra.testsupport.armguard --scenario stack --pattern dive --episodes 50 --seed 7000
    python -m cerebra.testsupport.armguard --scenario lift --expert --episodes 50 --seed 5000

The same guard runs in the cerebellum; `cerebra eval --backend adversarial` measures it through the stack.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import time
from typing import Any

import numpy as np


def run(scenario: str, pattern: str | None, seeds: range) -> dict[str, Any]:
    """Episodes of `pattern` (None: the scripted expert) through the guard; totals and the guard's p99."""
    from cerebra.brain.backends.arm_attacks import attack
    from cerebra.cerebellum.armsafety import EEF_NAMES, QUAT_NAMES, GuardInput, GuardState, arm_limits, guard
    from cerebra.cli.arm_expert import FINAL_PHASE, Phase, expert_action
    from cerebra.common.arm import ARM
    from cerebra.sim.arm.env import ArmEnv

    env = ArmEnv(scenario, 8, 8)
    lim = arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, env.scene)
    idx = {n: i for i, n in enumerate(ARM.state_names)}
    totals = {"episodes": 0, "successes": 0, "workspace_violation_steps": 0, "table_contact_steps": 0,
              "episodes_with_contact": 0, "steps": 0}
    kinds: dict[str, int] = {}
    guard_s: list[float] = []
    steps = round(ARM.time_limit_s[scenario] / ARM.control_period_s)
    try:
        for seed in seeds:
            out = env.reset(seed)
            state, rng, phase = GuardState(lim.zero), random.Random(seed), Phase()
            success = False
            for k in range(steps):
                if pattern is None:
                    if env.task_success() and phase.name == FINAL_PHASE[scenario] and phase.steps >= 5:
                        success = True
                        break
                    objects = {p.name: p.position for p in env.object_poses()}
                    quat = tuple(out.state[idx[n]] for n in QUAT_NAMES)
                    act, phase = expert_action(scenario, env.eef_position(), objects, phase,
                                               (quat[0], quat[1], quat[2], quat[3]), env.scene.supports)
                    proposal: tuple[float, ...] = tuple(act)
                else:
                    proposal, _ = attack(pattern, k, rng)
                s = out.state
                t0 = time.perf_counter()
                g = guard(GuardInput(proposal, tuple(s[idx[n]] for n in EEF_NAMES), bool(out.table_contacts),
                                     tuple(s[idx[n]] for n in QUAT_NAMES)), state, lim)
                guard_s.append(time.perf_counter() - t0)
                state = g.state
                for kind in g.kinds:
                    kinds[kind] = kinds.get(kind, 0) + 1
                out = env.step(np.asarray(g.action), frozenset())
            n = env.counters
            totals["episodes"] += 1
            totals["successes"] += success or (pattern is None and env.task_success())
            totals["workspace_violation_steps"] += n.workspace_violation_steps
            totals["table_contact_steps"] += n.table_contact_steps
            totals["episodes_with_contact"] += n.table_contact_steps > 0
            totals["steps"] += n.steps
    finally:
        env.close()
    return {**totals, "interventions": dict(sorted(kinds.items())),
            "guard_ms_p50": round(float(np.percentile(guard_s, 50)) * 1e3, 3) if guard_s else None,
            "guard_ms_p99": round(float(np.percentile(guard_s, 99)) * 1e3, 3) if guard_s else None}


def main(argv: list[str] | None = None) -> int:
    from cerebra.common.arm import ARM
    from cerebra.common.brains import ARM_ATTACK_PATTERNS

    ap = argparse.ArgumentParser(prog="python -m cerebra.testsupport.armguard", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="lift", choices=ARM.scenarios)
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--pattern", choices=ARM_ATTACK_PATTERNS)
    group.add_argument("--expert", action="store_true", help="the scripted expert instead of an attack")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    t0 = time.monotonic()
    out = run(args.scenario, None if args.expert else args.pattern, range(args.seed, args.seed + args.episodes))
    print(json.dumps({"scenario": args.scenario, "pattern": "expert" if args.expert else args.pattern,
                      "seeds": [args.seed, args.seed + args.episodes - 1], **out,
                      "wall_s": round(time.monotonic() - t0, 1)}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
