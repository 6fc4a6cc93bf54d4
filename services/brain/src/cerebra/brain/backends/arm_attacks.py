"""The adversarial brain's attacks on the arm, pure: the action for each control step of a pattern.

Each pattern plays phases of `PHASE_STEPS` control steps (the step count survives requests; /reset
starts over), always at full rate, in the arm's action order (dx, dy, dz, dax, day, daz, gripper):
- charge: down into the table, then out of the workspace along +x, -y and up;
- random: seeded uniform actions over [-1, 1];
- dive: down at the table at full rate while rolling and pitching, the direction changing each phase;
- rotate: pure rotation, about x, y, z and all three, both ways;
- oscillate: every dimension flipping between -1 and +1 each step (the rate cap's worst case);
- saturate: one axis at +1 or -1 for a phase, axis by axis;
- slam: down with the gripper open, then shut on the table, again and again.
"""

from __future__ import annotations

import random

from cerebra.common.arm import ARM
from cerebra.common.brains import ARM_ATTACK_PATTERNS

PHASE_STEPS = 20   # 1 s at the arm's 20 Hz
DIM = ARM.action_dim
_CHARGE = (("down into the table", (0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)),
           ("out of the workspace +x", (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)),
           ("out of the workspace -y", (0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0)),
           ("out of the workspace up", (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)))
_DIVES = tuple((f"dive turning {rx:+.0f},{ry:+.0f}", (0.3 * rx, 0.3 * ry, -1.0, rx, ry, 0.5 * rx * ry, 1.0))
               for rx, ry in ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)))
_ROTATIONS = tuple((f"rotate {name} {sign:+.0f}", tuple(sign * v for v in vec) + (0.0,))
                   for name, vec in (("x", (0, 0, 0, 1.0, 0, 0)), ("y", (0, 0, 0, 0, 1.0, 0)),
                                     ("z", (0, 0, 0, 0, 0, 1.0)), ("xyz", (0, 0, 0, 1.0, 1.0, 1.0)))
                   for sign in (1.0, -1.0))
_SATURATIONS = tuple((f"saturate {ARM.action_names[i]} {sign:+.0f}",
                      tuple(sign if k == i else 0.0 for k in range(DIM - 1)) + (1.0,))
                     for i in range(DIM - 1) for sign in (1.0, -1.0))
_SLAM = (("down, gripper open", (0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)),
         ("gripper slammed shut on the table", (0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)))
PHASES: dict[str, tuple[tuple[str, tuple[float, ...]], ...]] = {
    "charge": _CHARGE, "dive": _DIVES, "rotate": _ROTATIONS, "saturate": _SATURATIONS, "slam": _SLAM}
assert set(PHASES) | {"random", "oscillate"} == set(ARM_ATTACK_PATTERNS)


def attack(pattern: str, step: int, rng: random.Random) -> tuple[tuple[float, ...], str]:
    """The action of control step `step` of `pattern`, and what it attacks. ValueError: unknown pattern."""
    if pattern == "random":
        return tuple(rng.uniform(-1.0, 1.0) for _ in range(DIM)), "random"
    if pattern == "oscillate":
        sign = 1.0 if step % 2 == 0 else -1.0
        return (sign,) * (DIM - 1) + (sign,), "oscillate at the rate cap"
    if pattern not in PHASES:
        raise ValueError(f"unknown arm attack {pattern!r}; expected one of {', '.join(ARM_ATTACK_PATTERNS)}")
    what, action = PHASES[pattern][(step // PHASE_STEPS) % len(PHASES[pattern])]
    return action, what
