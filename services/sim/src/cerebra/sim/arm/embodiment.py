"""The robosuite Panda arm as cerebra-sim's embodiment (its facts: cerebra.common.arm.ARM)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from cerebra.common.arm import ARM
from cerebra.sim.embodiment import SimEmbodiment

if TYPE_CHECKING:
    from cerebra.sim.arm.engine import ArmEngine
    from cerebra.sim.settings import SimSettings


def build(settings: SimSettings) -> ArmEngine:
    from cerebra.sim.arm.engine import ArmConfig, ArmEngine

    cfg = ArmConfig(clock=settings.clock, width=settings.arm_camera_width, height=settings.arm_camera_height,
                    jpeg_quality=settings.jpeg_quality, action_timeout_s=settings.twist_timeout_s)
    return ArmEngine(cfg, settings.scenario, settings.seed)


def bench(args: argparse.Namespace) -> dict[str, Any]:
    from cerebra.sim.arm import bench as arm_bench

    result: dict[str, Any] = arm_bench.run(args.scenario, args.width or 128, args.height or 128, args.arm_steps,
                                           args.realtime_s)
    return result


PANDA = SimEmbodiment(kind=ARM.kind, scenarios=ARM.scenarios, build=build, bench=bench)
