"""`cerebra eval` with an arm scenario refuses what it cannot do: usage errors exit 2 before anything starts,
a stack that is not the arm exits 1; each with a clear message."""

from __future__ import annotations

import subprocess

from cerebra.cli.procs import ProcessGroup, console_script, free_port, sim_process
from cerebra.testsupport.cli import expect_exit_2


def test_an_unknown_scenario_is_refused_naming_the_arm_tasks() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "lift_the_fridge"],
                  must_say=["invalid choice", "lift", "stack", "pick_place_can"])


def test_a_mobile_only_flag_with_an_arm_scenario_is_refused() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "lift", "--plot", "map.png"],
                  must_say=["--plot", "mobile base only", "'lift'"])


def test_workers_need_stacks_of_their_own() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "stack", "--workers", "0"],
                  must_say=["--workers must be at least 1"])
    expect_exit_2("cerebra", ["eval", "--scenario", "lift", "--workers", "2", "--stack",
                              "sim=127.0.0.1:1,cerebellum=127.0.0.1:2"],
                  must_say=["--workers", "1 with --stack"])


def test_no_episodes_is_refused() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "stack", "--episodes", "0"],
                  must_say=["--episodes must be at least 1"])


def test_a_mobile_only_backend_with_an_arm_scenario_is_refused() -> None:
    expect_exit_2("cerebra", ["eval", "--scenario", "lift", "--backend", "rule"],
                  must_say=["'rule' drives only the mobile base", "lerobot, adversarial or none"])


def test_a_running_stack_that_serves_the_mobile_base_is_an_error() -> None:
    with ProcessGroup() as group:
        sim, addr, _ = sim_process(clock="lockstep", scenario="stage1")
        group.add(sim, wait_s=120)
        proc = subprocess.run([console_script("cerebra"), "eval", "--scenario", "lift", "--stack",
                               f"sim={addr},cerebellum=127.0.0.1:{free_port()}"],
                              capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "serves a mobile_base" in proc.stderr and "Traceback" not in proc.stderr
