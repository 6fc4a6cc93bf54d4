"""`cerebra_sim_arm`: the robosuite arm sim behind LeRobot's `Robot` interface (in process, real robosuite),
and the pure mapping from LeRobot features to the Sim contract (including the SO-100 follower's)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from lerobot.robots.utils import make_robot_from_config
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from cerebra.common.arm import ARM
from cerebra.sim.robot import spec
from cerebra.sim.robot.cerebra_sim_arm import CerebraSimArm
from cerebra.sim.robot.config_cerebra_sim_arm import CerebraSimArmConfig
from cerebra.sim.robot.settings import parse_robot_config

WIDTH, HEIGHT = 64, 48  # not square, so a swapped width/height shows
ZERO = dict.fromkeys(ARM.action_names, 0.0)


def config(tmp: Path, **kw: object) -> CerebraSimArmConfig:
    return CerebraSimArmConfig(calibration_dir=tmp, camera_width=WIDTH, camera_height=HEIGHT, **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Iterator[CerebraSimArm]:
    r = make_robot_from_config(config(tmp_path_factory.mktemp("cal")))  # LeRobot's own factory finds the class
    assert isinstance(r, CerebraSimArm)
    r.connect()
    yield r
    r.disconnect()


def test_features_are_known_before_connecting(tmp_path: Path) -> None:
    r = CerebraSimArm(config(tmp_path))
    assert not r.is_connected and r.is_calibrated
    assert r.observation_features == {**dict.fromkeys(ARM.state_names, float),
                                      "agentview": (HEIGHT, WIDTH, 3), "robot0_eye_in_hand": (HEIGHT, WIDTH, 3)}
    assert r.action_features == dict.fromkeys(("dx", "dy", "dz", "dax", "day", "daz", "gripper"), float)


def test_a_robot_not_connected_raises_lerobots_errors(tmp_path: Path) -> None:
    r = CerebraSimArm(config(tmp_path))
    for call in (r.get_observation, lambda: r.send_action(ZERO), r.disconnect):
        with pytest.raises(DeviceNotConnectedError):
            call()


def test_connecting_twice_raises(robot: CerebraSimArm) -> None:
    with pytest.raises(DeviceAlreadyConnectedError):
        robot.connect()


def test_observation_matches_the_features_and_images_are_upright(robot: CerebraSimArm) -> None:
    robot.reset_episode("lift", 4)
    obs = robot.get_observation()
    assert set(obs) == set(robot.observation_features)
    assert all(isinstance(obs[n], float) and math.isfinite(obs[n]) for n in ARM.state_names)
    for cam in ARM.camera_names:
        assert obs[cam].shape == (HEIGHT, WIDTH, 3) and obs[cam].dtype == np.uint8
    grey = obs["agentview"].mean(axis=2)
    # agentview looks down at the white table from the front: table below, robot and floor above.
    assert grey[HEIGHT // 2:].mean() > grey[: HEIGHT // 2].mean() + 40


def test_an_action_moves_the_end_effector(robot: CerebraSimArm) -> None:
    robot.reset_episode("lift", 0)
    z0 = robot.get_observation()["eef_z"]
    for _ in range(5):
        robot.send_action({**ZERO, "dz": 1.0})  # up, at most 5 cm per step
    assert robot.get_observation()["eef_z"] > z0 + 0.05
    for _ in range(5):
        robot.send_action(ZERO)  # settle
    z1 = robot.get_observation()["eef_z"]
    for _ in range(10):
        robot.send_action(ZERO)  # delta OSC: the zero action holds the pose
    assert abs(robot.get_observation()["eef_z"] - z1) < 0.003


def test_send_action_returns_the_clipped_action_it_applied(robot: CerebraSimArm) -> None:
    robot.reset_episode("lift", 1)
    sent = robot.send_action({**ZERO, "dx": 2.0, "dy": -3.0, "dz": 0.25, "gripper": -1.5})
    assert sent == {**ZERO, "dx": 1.0, "dy": -1.0, "dz": 0.25, "gripper": -1.0}


def test_bad_actions_are_refused_and_nothing_moves(robot: CerebraSimArm) -> None:
    robot.reset_episode("lift", 2)
    before = robot.get_observation()["eef_x"]
    for bad, needle in (({**ZERO, "dz": math.nan}, "finite"), ({"dx": 0.1}, "missing"),
                        ({**ZERO, "shoulder_pan.pos": 1.0}, "unknown")):
        with pytest.raises(ValueError, match=needle):
            robot.send_action(bad)
    assert robot.get_observation()["eef_x"] == before


def test_a_reset_with_the_same_seed_starts_the_same_episode(robot: CerebraSimArm) -> None:
    robot.reset_episode("lift", 7)
    robot.send_action({**ZERO, "dx": 0.5})
    a = robot.get_observation()
    robot.reset_episode("", 7)  # "" keeps the scenario
    robot.send_action({**ZERO, "dx": 0.5})
    b = robot.get_observation()
    assert all(a[n] == b[n] for n in ARM.state_names) and np.array_equal(a["agentview"], b["agentview"])
    with pytest.raises(ValueError, match="unknown scenario"):
        robot.reset_episode("stage1", 0)


def test_sim_arm_features_map_onto_the_arm_sims_spec(robot: CerebraSimArm) -> None:
    fm = spec.map_features(robot.observation_features, robot.action_features)
    low, high = spec.action_bounds(robot, fm.action_names)
    s = spec.robot_spec("cerebra_sim_arm", fm, low, high, robot.control_period_s, robot.scenarios)
    assert (s.kind, s.name, s.action.dim) == ("arm", "cerebra_sim_arm", 7)
    assert list(s.action.names) == list(ARM.action_names)  # what the cerebellum and brain already take
    assert (list(s.action.low), list(s.action.high)) == ([-1.0] * 7, [1.0] * 7)
    assert list(s.state_names) == list(ARM.state_names)
    assert [(c.name, c.width, c.height) for c in s.cameras] == [(c, WIDTH, HEIGHT) for c in ARM.camera_names]


def test_depth_and_odd_features_are_not_served_and_a_non_float_action_is_refused() -> None:
    fm = spec.map_features({"j.pos": float, "cam": (480, 640, 3), "cam_depth": (480, 640, 1)}, {"j.pos": float})
    assert (fm.state_names, [c.name for c in fm.cameras], fm.ignored) == (("j.pos",), ["cam"], ("cam_depth",))
    with pytest.raises(ValueError, match="base"):
        spec.map_features({}, {"base": (3,)})


def test_a_robot_without_known_bounds_is_unbounded() -> None:
    low, high = spec.action_bounds(object(), ["a", "b"])
    assert low == [-math.inf] * 2 and high == [math.inf] * 2


# The README's SO-100 command line.
SO100_FLAGS = ["--robot.type=so100_follower", "--robot.port=/dev/ttyACM0", "--robot.id=my_follower",
               "--robot.max_relative_target=5",
               "--robot.cameras={front: {type: opencv, index_or_path: 0, width: 640, height: 480, fps: 30}}"]


def test_so100_flags_parse_as_lerobot_parses_them() -> None:
    cfg = parse_robot_config(SO100_FLAGS)
    assert (cfg.type, cfg.port, cfg.id, cfg.use_degrees) == ("so100_follower", "/dev/ttyACM0", "my_follower", True)
    assert cfg.max_relative_target == 5.0 and cfg.disable_torque_on_disconnect
    assert (cfg.cameras["front"].width, cfg.cameras["front"].height) == (640, 480)


def test_robots_outside_lerobot_load_as_lerobots_parser_loads_plugins() -> None:
    cfg = parse_robot_config(["--robot.discover_packages_path=cerebra.sim.robot", "--robot.type=cerebra_sim_arm",
                              "--robot.seed=3"])
    assert (cfg.type, cfg.seed) == ("cerebra_sim_arm", 3)
    with pytest.raises(SystemExit) as exit_:
        parse_robot_config(["--robot.discover_packages_path=cerebra_no_such_pkg", "--robot.type=cerebra_sim_arm"])
    assert exit_.value.code == 2


def test_so100_follower_features_map_to_a_joint_space_spec(tmp_path: Path) -> None:
    """The real SO100Follower class, built without hardware (no serial port is opened before connect)."""
    pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (lerobot[feetech]) is not installed")
    cfg = parse_robot_config([*SO100_FLAGS, f"--robot.calibration_dir={tmp_path}"])
    r = make_robot_from_config(cfg)
    assert not r.is_connected
    fm = spec.map_features(r.observation_features, r.action_features)
    joints = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
    assert fm.action_names == fm.state_names == tuple(f"{j}.pos" for j in joints)
    assert [(c.name, c.width, c.height) for c in fm.cameras] == [("front", 640, 480)]
    low, high = spec.action_bounds(r, fm.action_names)
    assert low == [-180.0] * 5 + [0.0] and high == [180.0] * 5 + [100.0]  # degrees; the gripper 0..100
