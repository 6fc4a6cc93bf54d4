"""`cerebra bench sim --scenario lift`: the arm's lockstep and realtime step cost (both cameras on).

Figures (last line of the bench, one JSON object): lockstep_step_ms (median wall time of one lockstep
SendAction: control step + both camera renders + JPEG + publish), lockstep_step_ms_p90,
lockstep_cpu_ms_per_step (CPU of all threads per step), realtime_obs_per_s (target 20),
realtime_step_interval_ms_p50 / _p90 (sim time between consecutive observations / wall arrival
gaps), realtime_rtf, realtime_cpu_frac.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np

from cerebra.common.arm import ARM
from cerebra.sim.arm.engine import ArmConfig, ArmEngine


def _ms(samples: list[float], q: float) -> float:
    return round(float(np.percentile(samples, q)) * 1e3, 3)


def _wiggle(i: int) -> list[float]:
    """A bounded, repeatable exploring action (keeps the arm moving near its start pose)."""
    phase = i * 0.3
    return [0.3 * np.sin(phase), 0.3 * np.cos(phase), 0.2 * np.sin(0.5 * phase), 0.0, 0.0, 0.0,
            1.0 if (i // 20) % 2 else -1.0]


def lockstep(scenario: str, width: int, height: int, steps: int) -> dict[str, float]:
    engine = ArmEngine(ArmConfig(clock="lockstep", width=width, height=height), scenario, 0)
    for i in range(10):  # warm-up (first renders, JIT of robosuite's numba kernels)
        engine.send_action(_wiggle(i))
    walls: list[float] = []
    c0 = time.process_time()
    for i in range(steps):
        t0 = time.perf_counter()
        engine.send_action(_wiggle(i))
        walls.append(time.perf_counter() - t0)
        if i % 100 == 99:
            engine.reset(scenario, i)
    cpu = time.process_time() - c0
    engine.stop()
    return {"lockstep_step_ms": _ms(walls, 50), "lockstep_step_ms_p90": _ms(walls, 90),
            "lockstep_cpu_ms_per_step": round(cpu / steps * 1e3, 3)}


def realtime(scenario: str, width: int, height: int, seconds: float) -> dict[str, float]:
    engine = ArmEngine(ArmConfig(clock="realtime", width=width, height=height), scenario, 0)
    sub = engine.broadcaster.subscribe(False)
    arrivals: list[tuple[float, float]] = []
    done = threading.Event()

    def reader() -> None:
        while not done.is_set():
            obs = sub.get(0.2)
            if obs is not None:
                arrivals.append((time.monotonic(), obs.sim_time))

    threading.Thread(target=reader, daemon=True).start()
    engine.start()
    time.sleep(1.0)
    arrivals.clear()
    cpu0, w0 = os.times(), time.monotonic()
    i = 0
    while time.monotonic() - w0 < seconds:
        engine.send_action(_wiggle(i))  # a 20 Hz driver
        i += 1
        time.sleep(ARM.control_period_s)
    cpu1, w1 = os.times(), time.monotonic()
    done.set()
    engine.stop()
    cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    gaps = [b[0] - a[0] for a, b in zip(arrivals, arrivals[1:], strict=False)]
    sim_span = arrivals[-1][1] - arrivals[0][1] if len(arrivals) > 1 else 0.0
    return {"realtime_obs_per_s": round(len(arrivals) / (w1 - w0), 2),
            "realtime_step_interval_ms_p50": _ms(gaps, 50) if gaps else 0.0,
            "realtime_step_interval_ms_p90": _ms(gaps, 90) if gaps else 0.0,
            "realtime_rtf": round(sim_span / (w1 - w0), 3), "realtime_cpu_frac": round(cpu / (w1 - w0), 3)}


def run(scenario: str, width: int, height: int, steps: int, realtime_s: float) -> dict[str, float]:
    out = lockstep(scenario, width, height, steps)
    print(f"arm lockstep ({scenario}, 2 cameras {width}x{height}): median {out['lockstep_step_ms']} ms per "
          f"step, p90 {out['lockstep_step_ms_p90']} ms", flush=True)
    out.update(realtime(scenario, width, height, realtime_s))
    print(f"arm realtime: {out['realtime_obs_per_s']} observations/s (target {1 / ARM.control_period_s:.0f}), "
          f"rtf {out['realtime_rtf']}, {out['realtime_cpu_frac'] * 100:.1f}% of one core", flush=True)
    return out
