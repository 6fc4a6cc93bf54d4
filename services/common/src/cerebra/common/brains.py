"""Names of the brain's backends (VLA_BACKEND), defined once for the brain and the CLI.

The brain maps each name to its implementation (`cerebra.brain.backends`); the CLI offers them
as `--backend` choices without importing the brain.
"""

from __future__ import annotations

BACKENDS: tuple[str, ...] = ("rule", "nav", "local-model", "ollama", "cloud", "lerobot", "adversarial")
DEFAULT_BACKEND = "nav"   # the mobile base's default brain: maps, explores, plans, then servos (VLA_BACKEND)
NO_BRAIN = "none"   # the CLI's choice for "no brain: the cerebellum's fallback only"
ARM_BACKENDS: tuple[str, ...] = ("lerobot", "adversarial", NO_BRAIN)   # the backends that can drive the arm (docs/CONTRACTS.md "Brain: the arm's /act")
ARM_DEFAULT_BACKEND = NO_BRAIN   # the arm has no default brain: a policy is trained for it (docs/training.md)
# The adversarial brain's modes (ADVERSARIAL_MODE): the mobile base knows charge and random; the arm all of
# these attack patterns (docs/CONTRACTS.md, "Brain: the adversarial backend").
MOBILE_ATTACK_PATTERNS: tuple[str, ...] = ("charge", "random")
ARM_ATTACK_PATTERNS: tuple[str, ...] = ("charge", "random", "dive", "rotate", "oscillate", "saturate", "slam")
