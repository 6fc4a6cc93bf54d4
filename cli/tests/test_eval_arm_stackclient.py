"""StackClient on a real lockstep arm sim (`cerebra-sim --scenario lift`): the commands the arm takes."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from cerebra.cli.procs import ProcessGroup, sim_process
from cerebra.cli.stackclient import StackClient


@pytest.fixture(scope="module")
def client() -> Iterator[StackClient]:
    with ProcessGroup() as group:
        sim, addr, _ = sim_process(clock="lockstep", scenario="lift")
        group.add(sim, wait_s=180)
        c = StackClient(addr)
        c.watch_observations(omit_image=True)
        yield c
        c.close()


def test_the_arm_is_nudged_with_a_zero_action_not_a_twist(client: StackClient) -> None:
    client.reset("lift", 0)
    ack = client.nudge()  # a zero twist here was FAILED_PRECONDITION
    assert list(ack.values) == [0.0] * 7
    assert client.ground_truth().steps == 1


def test_reset_sim_falls_back_to_a_zero_action_when_the_first_observation_is_missed(
        client: StackClient, monkeypatch: pytest.MonkeyPatch) -> None:
    # The case the fallback is for: the stream subscribed after Reset published, so the first wait
    # sees nothing of the new episode; the zero command must make the arm sim publish another.
    real_wait = client.wait_obs
    calls: list[float] = []

    def miss_the_first(pred: Any, timeout_s: float) -> Any:
        calls.append(timeout_s)
        return None if len(calls) == 1 else real_wait(pred, timeout_s)

    monkeypatch.setattr(client, "wait_obs", miss_the_first)
    arena, obs = client.reset_sim("lift", 3)
    assert len(calls) == 2
    assert obs.episode_id == arena.episode_id and arena.scenario == "lift"
    assert client.ground_truth().steps == 1  # the zero action stepped the arm once
