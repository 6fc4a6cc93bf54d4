"""A running lockstep stack (sim, brain, cerebellum as real processes) for closed-loop tests."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from cerebra.cli.procs import ProcessGroup, brain_process, cerebellum_process, sim_process


@contextmanager
def lockstep_stack(backend: str, brain_hz: float) -> Iterator[str]:
    """Yield the `sim=...,cerebellum=...,brain=...` spec that `cerebra eval --stack` takes."""
    with ProcessGroup() as group:
        sim, sim_addr, _ = sim_process(clock="lockstep")
        group.add(sim, wait_s=120)
        brain, brain_url = brain_process(backend)
        group.add(brain, wait_s=120)
        cerebellum, cb_addr, _ = cerebellum_process(sim_addr=sim_addr, brain_url=brain_url, brain_hz=brain_hz,
                                                    lockstep=True)
        group.add(cerebellum, wait_s=60)
        yield f"sim={sim_addr},cerebellum={cb_addr},brain={brain_url}"
