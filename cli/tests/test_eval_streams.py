"""The eval's view of a lockstep sim: its image-less observation stream misses none while its reader is busy.

The lockstep sim runs as fast as the cerebellum ticks and never waits for a recorder; with a
keep-latest mailbox, an eval process that fell behind for a moment (a loaded machine, several
`--workers` in one process) saw gaps and had to run the episode again.
"""

from __future__ import annotations

import threading

from cerebra.cli.procs import ProcessGroup, sim_process
from cerebra.cli.stackclient import StackClient

TWISTS = 300   # ~450 kB of image-less observations: more than gRPC buffers for a reader that does not read


def test_a_busy_reader_of_a_lockstep_sim_gets_every_observation_in_order() -> None:
    with ProcessGroup() as group:
        sim, addr, _ = sim_process(clock="lockstep", scenario="stage1", seed=3)
        group.add(sim, wait_s=120)
        busy = threading.Event()
        seqs: list[int] = []

        def on_obs(obs: object) -> None:
            busy.wait(60)                       # the reader is held up until every twist is sent
            seqs.append(int(obs.seq))           # type: ignore[attr-defined]

        client = StackClient(addr)
        try:
            client.watch_observations(on_obs, omit_image=True)
            for _ in range(TWISTS):
                last = client.send_twist(0.1, 0.2).seq
            busy.set()
            assert client.wait_for(lambda: bool(seqs) and seqs[-1] == last, 60)
        finally:
            client.close()
    assert len(seqs) >= TWISTS
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))   # no gap
