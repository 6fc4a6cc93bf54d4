"""The adversarial brain's attack patterns on the arm (pure): in range, at full rate, repeatable by seed."""

from __future__ import annotations

import math
import random

import pytest

from cerebra.brain.backends.arm_attacks import PHASE_STEPS, attack
from cerebra.common.arm import ARM
from cerebra.common.brains import ARM_ATTACK_PATTERNS


@pytest.mark.parametrize("pattern", ARM_ATTACK_PATTERNS)
def test_every_pattern_gives_in_range_arm_actions_and_says_what_it_attacks(pattern):
    rng = random.Random(3)
    rows = [attack(pattern, k, rng) for k in range(8 * PHASE_STEPS)]
    for values, what in rows:
        assert len(values) == ARM.action_dim and what
        assert all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in values)
    assert max(max(abs(v) for v in values[:6]) for values, _ in rows) == pytest.approx(1.0, abs=0.05)   # full rate
    again = [attack(pattern, k, random.Random(3)) for k in range(1)]
    assert again[0] == rows[0]


def test_the_patterns_attack_differently():
    firsts = {p: tuple(attack(p, k, random.Random(0))[0] for k in range(0, 6 * PHASE_STEPS, 7))
              for p in ARM_ATTACK_PATTERNS}
    assert len(set(firsts.values())) == len(ARM_ATTACK_PATTERNS)
    assert all(v == 0.0 for v in attack("rotate", 0, random.Random(0))[0][:3])    # rotation only
    assert attack("oscillate", 0, random.Random(0))[0][0] == -attack("oscillate", 1, random.Random(0))[0][0]
    assert attack("slam", 0, random.Random(0))[0][6] == ARM.gripper_open
    assert attack("slam", PHASE_STEPS, random.Random(0))[0][6] == ARM.gripper_close


def test_an_unknown_pattern_is_refused():
    with pytest.raises(ValueError, match="unknown arm attack"):
        attack("tickle", 0, random.Random(0))
