"""One tick accounting for every robot: a control tick that overruns (the cerebellum process paused
for several periods, as a loaded host would) is counted in Status.loop.overruns and in
cerebra_cerebellum_tick_overruns_total, for the mobile base and for the arm alike."""

from __future__ import annotations

import os
import re
import signal
import time

import pytest
from cerebellum_procs import cb_stub, metrics_text, start_cerebellum, start_sim

from cerebra.common.polling import wait_until
from cerebra.v1 import cerebellum_pb2

PAUSE_S = 0.6     # > 1.5 periods of either robot's loop (10 Hz base, 20 Hz arm)


def overrun_series(cb) -> float:
    """The overrun counter's value; a missing series fails the test (a renamed metric must not read 0)."""
    m = re.search(r"^cerebra_cerebellum_tick_overruns_total (\S+)$", metrics_text(cb), re.M)
    assert m, "no cerebra_cerebellum_tick_overruns_total series"
    return float(m.group(1))


def loop_status(cb) -> cerebellum_pb2.LoopTiming:
    return cb_stub(cb).GetStatus(cerebellum_pb2.GetStatusRequest()).loop


@pytest.mark.parametrize("scenario", ["stage2", "lift"])
def test_a_tick_that_overruns_is_counted_on_each_robot(scenario):
    sim = start_sim("--clock", "realtime", "--scenario", scenario)
    cb = None
    try:
        cb = start_cerebellum(sim, None)
        wait_until(lambda: loop_status(cb).ticks >= 20, 30, what=f"ticking\n{cb.log()}")
        before, before_metric = loop_status(cb).overruns, overrun_series(cb)
        os.kill(cb.proc.pid, signal.SIGSTOP)
        try:
            time.sleep(PAUSE_S)
        finally:
            os.kill(cb.proc.pid, signal.SIGCONT)
        wait_until(lambda: loop_status(cb).overruns > before, 10, what=f"an overrun counted\n{cb.log()}")
        assert overrun_series(cb) > before_metric
    finally:
        if cb is not None:
            cb.stop()
        sim.stop()
