"""Which robot `cerebra up` starts, and which brain backends can drive it.

The scenario picks the robot (embodiments.py). A robot's brain may need telling which robot it drives
(the arm's: `LEROBOT_ROBOT=arm`, `ADVERSARIAL_ROBOT=arm`); a backend that cannot drive the robot
(for the arm: rule, nav and the VLMs) is refused before anything starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from cerebra.cli.embodiment import CliEmbodiment
from cerebra.cli.embodiments import EMBODIMENTS, for_scenario
from cerebra.common import brains


class UpConfigError(ValueError):
    """A stack `cerebra up` refuses to start (exit 2), with the message saying what to change."""


@dataclass(frozen=True)
class StackChoice:
    """The robot and the brain backend `up` starts."""

    robot: CliEmbodiment
    backend: str

    @property
    def brain_env(self) -> dict[str, str]:
        return dict(self.robot.brain_env)


def scenario_help() -> str:
    def robot(e: CliEmbodiment) -> str:
        others = [b for b in e.backends if b != brains.NO_BRAIN]
        brain = "" if e.default_backend != brains.NO_BRAIN else \
            f"; brain backend none unless --backend: {' or '.join(others)}"
        return f"{', '.join(e.scenarios)} ({e.label}{brain})"

    return f"first scenario; it picks the robot: {'; '.join(robot(e) for e in EMBODIMENTS)}. Default: the sim's (stage1)"


def choose(scenario: str | None, backend: str | None, env: Mapping[str, str]) -> StackChoice:
    """The robot and backend for `--scenario`/`--backend` (None = not given). Not given: VLA_BACKEND from `env`
    (only when it can drive the robot), else the robot's default (rule for the mobile base, none for the arm).
    UpConfigError for an unknown backend or a given one that cannot drive the robot."""
    robot = for_scenario(scenario)
    from_env = env.get("VLA_BACKEND") or None
    if robot.default_backend == brains.NO_BRAIN and from_env not in robot.backends:
        from_env = None  # a shell's mobile default does not make `up --scenario lift` (no default brain) fail
    given, origin = (backend, "--backend") if backend else (from_env, "VLA_BACKEND")
    chosen = given or robot.default_backend
    if chosen not in (*brains.BACKENDS, brains.NO_BRAIN):
        raise UpConfigError(f"{origin} {chosen!r} is not a brain backend; choose one of "
                            f"{', '.join((*brains.BACKENDS, brains.NO_BRAIN))}")
    if chosen not in robot.backends:
        ok = robot.backends
        raise UpConfigError(f"{origin} {chosen!r} drives only the mobile base, and scenario {scenario!r} is "
                            f"{robot.label}; use --backend {', '.join(ok[:-1])} or {ok[-1]} "
                            "(none: the cerebellum alone, no brain)")
    return StackChoice(robot=robot, backend=chosen)
