"""Which robot `cerebra up` starts, and which brain backends can drive it.

The scenario picks the robot (the sim serves the arm for `ARM.scenarios`, the mobile base otherwise).
The arm's brain must be told it drives the arm (`LEROBOT_ROBOT=arm`, `ADVERSARIAL_ROBOT=arm`);
the mobile-only backends (rule, nav and the VLMs) cannot drive it at all, and are refused before
anything starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from cerebra.common import brains
from cerebra.common.arm import ARM

# What the brain needs in its environment to serve the arm's /act shape.
ARM_BRAIN_ENV: dict[str, str] = {"LEROBOT_ROBOT": ARM.kind, "ADVERSARIAL_ROBOT": ARM.kind}


class UpConfigError(ValueError):
    """A stack `cerebra up` refuses to start (exit 2), with the message saying what to change."""


@dataclass(frozen=True)
class StackChoice:
    """The robot and the brain backend `up` starts."""

    arm: bool
    backend: str

    @property
    def brain_env(self) -> dict[str, str]:
        return dict(ARM_BRAIN_ENV) if self.arm else {}


def is_arm_scenario(scenario: str | None) -> bool:
    return scenario in ARM.scenarios


def scenario_help() -> str:
    return (f"first scenario; it picks the robot: stage1..stage4 (mobile base) or {', '.join(ARM.scenarios)} "
            "(the robosuite Panda arm; brain backend none unless --backend: lerobot or adversarial). "
            "Default: the sim's (stage1)")


def choose(scenario: str | None, backend: str | None, env: Mapping[str, str]) -> StackChoice:
    """The robot and backend for `--scenario`/`--backend` (None = not given). Not given: VLA_BACKEND from `env`
    (for the arm only when it can drive the arm), else rule for the mobile base and none for the arm.
    UpConfigError for an unknown backend or a given one that cannot drive the arm."""
    arm = is_arm_scenario(scenario)
    from_env = env.get("VLA_BACKEND") or None
    if arm and from_env not in brains.ARM_BACKENDS:
        from_env = None  # a shell's mobile default does not make `up --scenario lift` fail
    given, origin = (backend, "--backend") if backend else (from_env, "VLA_BACKEND")
    chosen = given or (brains.ARM_DEFAULT_BACKEND if arm else brains.DEFAULT_BACKEND)
    if chosen not in (*brains.BACKENDS, brains.NO_BRAIN):
        raise UpConfigError(f"{origin} {chosen!r} is not a brain backend; choose one of "
                            f"{', '.join((*brains.BACKENDS, brains.NO_BRAIN))}")
    if arm and chosen not in brains.ARM_BACKENDS:
        raise UpConfigError(f"{origin} {chosen!r} drives only the mobile base, and scenario {scenario!r} is the "
                            f"arm; use --backend {', '.join(brains.ARM_BACKENDS[:-1])} or {brains.ARM_BACKENDS[-1]} "
                            "(none: the cerebellum alone, no brain)")
    return StackChoice(arm=arm, backend=chosen)
