"""`cerebra bench cerebellum --scenario lift|stack|pick_place_can`: the arm loop's timing at its own
rate (20 Hz) against the real realtime arm sim, with a stand-in brain answering action chunks.

Figures (last stdout line, JSON): tick_error_ms_p50 / tick_error_ms_p99 (|tick period - control
period|, goal p99 <= 3 ms), obs_to_action_ms_p99 (observation received -> SendAction handed to gRPC,
fresh observations), tick_compute_ms_p99, arm_guard_us_p50/p99 (one pass of the safety layer), ticks and
the share of ticks by decision source. The loop runs in this process, as in the service.
"""

from __future__ import annotations

import json
import math
import sys
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np

CHUNK = 10


def serve_brain(delay_s: float, dt_s: float) -> None:
    """An arm brain stand-in: every /act answered after `delay_s` with a chunk of gentle 7-D actions."""
    rows = [[0.2 * float(np.sin(i / 3.0)), 0.0, 0.0, 0.0, 0.0, 0.0, -1.0] for i in range(CHUNK)]
    body = json.dumps({"action": {"values": rows[0]}, "actions": [{"values": r} for r in rows],
                       "action_dt_s": dt_s, "model": "bench-arm"}).encode()

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def do_POST(self) -> None:
            self.rfile.read(int(self.headers.get("Content-Length", 0)))
            time.sleep(delay_s if self.path == "/act" else 0.0)
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *a: object) -> None:  # noqa: A002
            pass

    srv = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    print(f"listening on {srv.server_address[1]}", flush=True)
    srv.serve_forever()


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def guard_us(samples: int = 2000, seed: int = 0) -> tuple[float, float]:
    """(p50, p99) microseconds of one pass of the safety layer over random states and proposals in a
    Lift-like scene (half of them trip the workspace, the supports, the tilt or the rate cap)."""
    import random

    from cerebra.common.arm import ARM, Box, Scene

    from .armsafety import GuardInput, GuardState, arm_limits, guard

    table = Box((-0.4, -0.4, 0.75), (0.4, 0.4, 0.8), "table")   # for timing only
    lim = arm_limits(ARM.action_names, ARM.action_low, ARM.action_high,
                     Scene((table,), Box((-0.4, -0.4, 0.8), (0.4, 0.4, 1.4)), (-0.56, 0.0, 0.912)))
    rng = random.Random(seed)
    times = []
    for _ in range(samples):
        eef = (rng.uniform(-0.45, 0.45), rng.uniform(-0.45, 0.45), rng.uniform(0.78, 1.3))
        t = rng.uniform(0.0, 0.8)
        quat = (math.cos(t / 2), 0.0, -math.sin(t / 2), 0.0)     # pointing down, tilted by t about y (x, y, z, w)
        proposal = tuple(rng.uniform(-1.5, 1.5) for _ in range(7))
        st = GuardState(tuple(rng.uniform(-1.0, 1.0) for _ in range(7)))
        t0 = time.perf_counter()
        guard(GuardInput(proposal, eef, False, quat), st, lim)
        times.append((time.perf_counter() - t0) * 1e6)
    return _pct(times, 50), _pct(times, 99)


def run(scenario: str, duration_s: float, brain_delay_s: float) -> dict[str, Any]:
    import grpc

    from cerebra.common.grpc_util import wait_for_serving
    from cerebra.v1 import sim_pb2, sim_pb2_grpc

    from .armloop import ArmLoop
    from .benchprocs import sim_command
    from .benchprocs import spawn as _spawn
    from .loop import tune_interpreter
    from .robotspec import fetch_spec
    from .settings import CerebellumSettings

    sim, m = _spawn([sim_command(), "--host", "127.0.0.1", "--grpc-port", "0", "--metrics-port", "0", "--clock",
                     "realtime", "--scenario", scenario], r"gRPC listening on [^ ]+:(\d+)", "stderr")
    sim_addr = f"127.0.0.1:{m.group(1)}"
    brain, bm = _spawn([sys.executable, "-m", "cerebra.cerebellum.armbench", str(brain_delay_s)],
                       r"listening on (\d+)", "stdout")
    loop = None
    try:
        wait_for_serving(sim_addr, timeout_s=120)
        spec = fetch_spec(sim_addr)
        sim_pb2_grpc.SimStub(grpc.insecure_channel(sim_addr)).Reset(sim_pb2.ResetRequest(scenario=scenario, seed=0))
        cfg = CerebellumSettings(sim_addr=sim_addr, brain_url=f"http://127.0.0.1:{bm.group(1)}",
                                 brain_timeout_s=brain_delay_s + 2, action_freshness_s=brain_delay_s + 3)
        loop = ArmLoop(cfg, spec, record=True).start()
        tune_interpreter()   # as the service does
        loop.set_instruction("lift the cube")
        print(f"running {duration_s:.0f} s against the realtime {scenario} arm sim at {spec.control_hz:g} Hz, "
              f"brain {brain_delay_s:g} s/request", flush=True)
        time.sleep(2.0 + duration_s)
        first = loop.records[0].start if loop.records else 0.0
        recs = [r for r in loop.records if r.start >= first + 2.0]
        compute_ms = [r.compute_s * 1000 for r in recs]
        period = spec.control_period_s
    finally:
        if loop is not None:
            loop.stop(send_stop=True)
        brain.terminate()
        sim.terminate()
        brain.wait(10)
        sim.wait(15)
    if len(recs) < 10:
        raise SystemExit("too few ticks recorded")
    err_ms = [abs(p - period) * 1000 for p in np.diff([r.start for r in recs])]
    o2a_ms = [(r.sent - r.obs_recv) * 1000 for r in recs if r.fresh]
    sources: dict[str, int] = {}
    for r in recs:
        sources[r.source] = sources.get(r.source, 0) + 1
    g50, g99 = guard_us()
    print(f"ticks {len(recs)}, fresh observations {len(o2a_ms)}, sources {sources}")
    print(f"tick error ms: p50 {_pct(err_ms, 50):.3f} p99 {_pct(err_ms, 99):.3f} max {max(err_ms):.3f}; "
          f"obs->action ms p99 {_pct(o2a_ms, 99):.3f}; tick compute ms p99 {_pct(compute_ms, 99):.3f}")
    return {"tick_error_ms_p50": round(_pct(err_ms, 50), 3), "tick_error_ms_p99": round(_pct(err_ms, 99), 3),
            "obs_to_action_ms_p99": round(_pct(o2a_ms, 99), 3), "tick_compute_ms_p99": round(_pct(compute_ms, 99), 3),
            "arm_guard_us_p50": round(g50, 2), "arm_guard_us_p99": round(g99, 2), "arm_ticks": len(recs),
            "arm_fresh_share": round(len(o2a_ms) / len(recs), 3)}


if __name__ == "__main__":   # the brain stand-in: python -m cerebra.cerebellum.armbench DELAY_S
    from cerebra.common.arm import ARM

    serve_brain(float(sys.argv[1]), ARM.control_period_s)
