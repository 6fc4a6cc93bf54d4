"""A policy's action against the arm's spec (lerobot_arm.action_fit): equal and equally named passes;
anything else is refused naming both, except a shorter action that the policy's own config declares
padded (SmolVLA's max_action_dim) with the arm's first names."""

from __future__ import annotations

from typing import Any

import pytest

from cerebra.brain.lerobot_arm import action_fit, feature_names
from cerebra.brain.policy import ConfigError
from cerebra.common.arm import ARM

PANDA = list(ARM.action_names)


def config(shape: list[int], names: Any = None, **extra: Any) -> dict[str, Any]:
    action: dict[str, Any] = {"type": "ACTION", "shape": shape}
    if names is not None:
        action["names"] = names
    return {"output_features": {"action": action}, **extra}


@pytest.mark.parametrize("names", [None, PANDA, {"motors": PANDA}])
def test_the_arms_own_action_passes(names):
    assert action_fit(config([7], names), "p") == 7


def test_a_declared_padding_with_the_arms_first_names_passes():
    assert action_fit(config([6], PANDA[:6], max_action_dim=32), "p") == 6


@pytest.mark.parametrize(("cfg", "says"), [
    (config([6]), "6 values (unnamed), the arm takes 7 (dx, dy, dz, dax, day, daz, gripper); a shorter"),
    (config([6], PANDA[:6]), "max_action_dim"),                                   # no padded size declared
    (config([6], None, max_action_dim=32), "6 values (unnamed)"),                 # names cannot line up
    (config([6], [f"j{i}.pos" for i in range(6)], max_action_dim=32), "6 values (j0.pos"),
    (config([6], PANDA[:6], max_action_dim=6), "max_action_dim"),                 # too small to hold the arm's
    (config([7], [f"j{i}.pos" for i in range(7)]), "7 values (j0.pos, j1.pos"),   # same size, other actions
    (config([8]), "8 values (unnamed), the arm takes 7"),
    (config([1, 7]), "shape [1, 7]"),
    ({}, "shape none"),
])
def test_any_other_action_is_refused_naming_both(cfg, says):
    with pytest.raises(ConfigError) as err:
        action_fit(cfg, "p")
    assert says in str(err.value) and "the arm takes 7" in str(err.value)


def test_feature_names_reads_a_list_or_lerobots_motor_dict():
    assert feature_names({"names": ["a", "b"]}) == ["a", "b"]
    assert feature_names({"names": {"motors": ["a"]}}) == ["a"]
    assert feature_names({"names": None}) is None and feature_names({}) is None
