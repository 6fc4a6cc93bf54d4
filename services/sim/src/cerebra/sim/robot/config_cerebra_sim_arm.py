"""`CerebraSimArmConfig`: the `--robot.type=cerebra_sim_arm` choice of LeRobot's RobotConfig registry."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots.config import RobotConfig

from cerebra.common.arm import ARM


@RobotConfig.register_subclass("cerebra_sim_arm")
@dataclass(kw_only=True)
class CerebraSimArmConfig(RobotConfig):
    """The robosuite Panda arm sim (cerebra.sim.arm) as a LeRobot robot; flags `--robot.scenario=...` etc."""

    scenario: str = "lift"      # one of ARM.scenarios: the task of the first episode
    seed: int = 0               # seed of the first episode (object placement, robot init noise)
    camera_width: int = 128     # width of each camera image (agentview, robot0_eye_in_hand)
    camera_height: int = 128

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.scenario not in ARM.scenarios:
            raise ValueError(f"scenario must be one of {', '.join(ARM.scenarios)}, got {self.scenario!r}")
        if not (16 <= self.camera_width <= 1024 and 16 <= self.camera_height <= 1024):
            raise ValueError("camera_width and camera_height must be within [16, 1024]")
        if self.seed < 0:
            raise ValueError("seed must be >= 0")
