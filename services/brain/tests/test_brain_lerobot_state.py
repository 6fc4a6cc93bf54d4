"""The lerobot backend refuses impossible state (a negative distance, 1e308, an absurd speed) with a 422
that names the key, instead of clipping it into something a policy would act on."""

from __future__ import annotations

import pytest

from cerebra.brain.backends.lerobot import StateError, StateReader

NAMES = ["odom_v", "odom_omega", "front_min_m", "left_min_m", "right_min_m", "global_min_m"]
GOOD = {"odom": {"v": 0.1, "omega": 0.0},
        "scan": {"front_min_m": 1.0, "left_min_m": 3.5, "right_min_m": 0.3, "global_min_m": 0.3}}


def reader() -> StateReader:
    return StateReader(NAMES, {}, 15.0, 20.0)


@pytest.mark.parametrize("section,key,value", [("scan", "front_min_m", -5.0), ("scan", "front_min_m", 1e308),
                                               ("scan", "global_min_m", -0.01), ("odom", "v", 1e308),
                                               ("odom", "omega", -50.0)])
def test_impossible_state_is_refused_naming_the_key(section, key, value):
    ctx = {**GOOD, section: {**GOOD[section], key: value}}
    with pytest.raises(StateError) as err:
        reader().read(ctx)
    name = key if section == "scan" else f"odom_{key}"
    assert f"{name!r}" in str(err.value) and "impossible" in str(err.value)
    assert StateError.status == 422


def test_possible_state_is_read_and_far_distances_clipped_to_range_max():
    state, used = reader().read({**GOOD, "scan": {**GOOD["scan"], "left_min_m": 12.0}})
    assert used == [] and state.tolist()[3] == pytest.approx(3.5) and state.tolist()[0] == pytest.approx(0.1)
