"""`cerebra eval` with an arm scenario refuses what it cannot do (exit 2, a clear message, no stack started)."""

from __future__ import annotations

from cerebra.testsupport.cli import expect_exit_2


def test_an_unknown_scenario_is_refused_naming_the_arm_tasks() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "lift_the_fridge"],
                  must_say=["invalid choice", "lift", "stack", "pick_place_can"])


def test_a_mobile_only_flag_with_an_arm_scenario_is_refused() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "lift", "--plot", "map.png"],
                  must_say=["--plot", "mobile base only", "'lift'"])


def test_no_episodes_is_refused() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "stack", "--episodes", "0"],
                  must_say=["--episodes must be at least 1"])


def test_a_mobile_only_backend_with_an_arm_scenario_is_refused() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "lift", "--backend", "rule"],
                  must_say=["'rule' drives only the mobile base", "lerobot, adversarial or none"])
