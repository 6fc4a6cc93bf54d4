"""One episode on a running stack, as docs/CONTRACTS.md says: Stop -> Reset(scenario, seed) ->
SetInstruction -> watch until the consumer says it is over -> Stop.

`cerebra eval` and `cerebra record --source stack` are the consumers: each passes an
`EpisodeWatcher` that reads the client's streams and decides when the episode has ended. The
driver owns what both share: settling the robot before and after, waiting for the new episode's
first observation, the wall-clock limit, and failing loudly when the sim stops advancing or a
stream drops (`StackError` from the client).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

from cerebra.cli.evalmetrics import REST_V
from cerebra.cli.stackclient import StackClient, StackError

STUCK_S = 30.0  # wall seconds without a new observation before the sim counts as stuck


class EpisodeTimeoutError(StackError):
    """The episode ran past its wall-clock limit (the stack kept running, just not to an end)."""


class EpisodeWatcher(Protocol):
    def started(self, episode_id: str, arena: Any) -> None:
        """The new episode's first observation has arrived; the instruction is set next."""

    def over(self) -> bool:
        """Called after each message from the streams: True once the episode has ended."""

    def wrap_up(self) -> None:
        """Called once over() said so, before the robot is stopped."""


@dataclass(frozen=True)
class EpisodeSpec:
    scenario: str
    seed: int
    instruction: str
    instruction_id: str = ""  # "" = the cerebellum picks one
    time_limit_s: float = 0.0  # 0 = the arena's
    max_wall_s: float = 0.0  # 0 = 3x the time limit, at least 120 s


@dataclass(frozen=True)
class DrivenEpisode:
    episode_id: str
    arena: Any  # sim_pb2.Arena
    previous_episode_id: str  # the cerebellum's episode just before the instruction was set
    instruction_id: str
    time_limit_s: float
    wall_s: float


def time_limit(spec: EpisodeSpec, arena: Any) -> float:
    return float(spec.time_limit_s or arena.time_limit_s or 60.0)


def wall_limit(spec: EpisodeSpec, limit_s: float) -> float:
    return spec.max_wall_s or max(120.0, 3 * limit_s)


def stop_and_settle(client: StackClient, clock: str, timeout_s: float = 10.0) -> None:
    """Stop, then wait until the cerebellum has sent its stop twist and the sim stands still.

    clock: "lockstep" / "realtime" for a stack we started, "external" = ask the cerebellum.
    """
    client.stop()
    deadline = time.monotonic() + timeout_s
    last_t = None
    stable = 0
    while time.monotonic() < deadline:
        st, gt = client.status(), client.ground_truth()
        twist_zero = st.last_twist.linear_x == 0.0 and st.last_twist.angular_z == 0.0
        if clock == "realtime" or (clock == "external" and not st.lockstep):
            if twist_zero and not st.instruction and gt.speed < REST_V:
                return
        else:
            stable = stable + 1 if (twist_zero and not st.instruction and gt.sim_time == last_t) else 0
            if stable >= 2:
                return
        last_t = gt.sim_time
        time.sleep(0.02)


def _latest_time(client: StackClient, episode_id: str) -> float:
    obs = client.latest_obs
    return float(obs.sim_time) if obs is not None and obs.episode_id == episode_id else -1.0


def _watch(client: StackClient, spec: EpisodeSpec, watcher: EpisodeWatcher, episode_id: str,
           wall0: float, max_wall: float) -> None:
    last_progress = (time.monotonic(), -1.0)
    while not watcher.over():
        now = time.monotonic()
        latest_t = _latest_time(client, episode_id)
        if latest_t > last_progress[1]:
            last_progress = (now, latest_t)
        elif now - last_progress[0] > STUCK_S:
            raise StackError(f"episode {spec.scenario}/{spec.seed}: sim time stuck at {latest_t:.1f}s "
                             f"for {STUCK_S:.0f} s")
        if now - wall0 > max_wall:
            raise EpisodeTimeoutError(f"episode {spec.scenario}/{spec.seed}: over {max_wall:.0f} s of wall time")
        client.wait(0.01)


def drive_episode(client: StackClient, spec: EpisodeSpec, watcher: EpisodeWatcher, clock: str) -> DrivenEpisode:
    """Run one episode; the client must watch observations (and the cerebellum's status)."""
    wall0 = time.monotonic()
    stop_and_settle(client, clock)
    resp = client.reset(spec.scenario, spec.seed)
    episode_id, arena = resp.episode_id, resp.arena
    # The instruction's first tick must use the new episode's first observation. An idle lockstep
    # cerebellum does not tick (its status keeps the old episode), so wait until the observation has
    # reached this process's stream (the cerebellum's is as fast) and a bit more; a consumer detects
    # a first tick on the old episode from previous_episode_id.
    if client.wait_obs(lambda o: o.episode_id == episode_id, 30.0) is None:
        raise StackError("no observation of the new episode arrived from the sim")
    watcher.started(episode_id, arena)
    limit = time_limit(spec, arena)
    time.sleep(0.05)
    previous = str(client.status().episode_id)
    instruction_id = client.set_instruction(spec.instruction, spec.instruction_id)
    try:
        _watch(client, spec, watcher, episode_id, wall0, wall_limit(spec, limit))
        watcher.wrap_up()
    except BaseException:
        _stop_quietly(client)
        raise
    stop_and_settle(client, clock)
    return DrivenEpisode(episode_id, arena, previous, instruction_id, limit, time.monotonic() - wall0)


def _stop_quietly(client: StackClient) -> None:
    """Best effort: leave the robot stopped when an episode fails (the cerebellum may be gone)."""
    try:
        client.stop()
    except StackError:
        pass
