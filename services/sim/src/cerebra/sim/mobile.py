"""The mobile base (a TurtleBot3-Waffle-class robot in walled arenas) as cerebra-sim's embodiment."""

from __future__ import annotations

from typing import TYPE_CHECKING

from cerebra.common.robot import MOBILE_BASE
from cerebra.sim.embodiment import SimEmbodiment
from cerebra.sim.scenarios import SCENARIOS

if TYPE_CHECKING:
    from cerebra.sim.engine import EngineConfig, MobileEngine
    from cerebra.sim.settings import SimSettings


def engine_config(settings: SimSettings) -> EngineConfig:
    from cerebra.sim.engine import EngineConfig

    return EngineConfig(clock=settings.clock, width=settings.camera_width, height=settings.camera_height,
                        camera_hz=settings.camera_hz, lidar_hz=settings.lidar_hz, physics_hz=settings.physics_hz,
                        jpeg_quality=settings.jpeg_quality, twist_timeout_s=settings.twist_timeout_s,
                        obs_latency_s=settings.obs_latency_ms / 1000.0)


def build(settings: SimSettings) -> MobileEngine:
    from cerebra.sim.engine import MobileEngine

    return MobileEngine(engine_config(settings), settings.scenario, settings.seed)


MOBILE = SimEmbodiment(kind=MOBILE_BASE.kind, scenarios=tuple(SCENARIOS), build=build)
