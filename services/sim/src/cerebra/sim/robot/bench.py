"""`python -m cerebra.sim.robot.bench`: what a client of cerebra-robot-bridge sees (one JSON line).

Against `--bridge HOST:PORT`, or a bridge it starts serving `--robot.type=cerebra_sim_arm`. Figures:
obs_per_s (observations streamed per wall second, target 1/control_period_s), obs_gap_ms_p50/_p90
(arrival gaps), send_action_ms_p50/_p90 (SendAction round trip; for cerebra_sim_arm one control step
with both renders), actions_per_s (SendAction calls back to back).
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import grpc
import numpy as np

from cerebra.common.net import free_port
from cerebra.common.procs import ServiceProcess, console_script, grpc_ok
from cerebra.v1 import sim_pb2, sim_pb2_grpc


def _ms(samples: list[float], q: float) -> float:
    return round(float(np.percentile(samples, q)) * 1e3, 2) if samples else 0.0


def stream_rate(stub: sim_pb2_grpc.SimStub, seconds: float) -> dict[str, float]:
    call = stub.StreamObservations(sim_pb2.StreamObservationsRequest())
    arrivals: list[float] = []
    threading.Timer(seconds, call.cancel).start()
    try:
        for _ in call:
            arrivals.append(time.monotonic())
    except grpc.RpcError as err:
        if err.code() != grpc.StatusCode.CANCELLED:
            raise
    gaps = [b - a for a, b in zip(arrivals[1:], arrivals[2:], strict=False)]  # the first is the latest kept
    return {"obs_per_s": round(len(gaps) / max(sum(gaps), 1e-9), 2), "obs_gap_ms_p50": _ms(gaps, 50),
            "obs_gap_ms_p90": _ms(gaps, 90)}


def action_cost(stub: sim_pb2_grpc.SimStub, n: int) -> dict[str, float]:
    dim = stub.GetRobotSpec(sim_pb2.GetRobotSpecRequest()).action.dim
    walls: list[float] = []
    t_all = time.perf_counter()
    for i in range(n):
        values = [0.3 * np.sin(0.3 * i)] + [0.0] * (dim - 1)
        t0 = time.perf_counter()
        stub.SendAction(sim_pb2.ActionVector(values=values), timeout=30)
        walls.append(time.perf_counter() - t0)
    return {"send_action_ms_p50": _ms(walls, 50), "send_action_ms_p90": _ms(walls, 90),
            "actions_per_s": round(n / (time.perf_counter() - t_all), 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cerebra.sim.robot.bench", description=__doc__)
    ap.add_argument("--bridge", default="", help="a running bridge's HOST:PORT; empty = start cerebra_sim_arm")
    ap.add_argument("--seconds", type=float, default=10.0, help="how long to stream")
    ap.add_argument("--actions", type=int, default=100, help="how many SendActions to time")
    args = ap.parse_args(argv)
    svc = None
    addr = args.bridge
    if not addr:
        addr = f"127.0.0.1:{free_port()}"
        svc = ServiceProcess("bridge", [console_script("cerebra-robot-bridge"), "--host", "127.0.0.1",
                                        "--grpc-port", addr.rsplit(":", 1)[1], "--metrics-port", "0",
                                        "--robot.type=cerebra_sim_arm"], ready=lambda: grpc_ok(addr))
        svc.start().wait_ready(300)
    try:
        with grpc.insecure_channel(addr) as channel:
            stub = sim_pb2_grpc.SimStub(channel)
            out = {**stream_rate(stub, args.seconds), **action_cost(stub, args.actions)}
    finally:
        if svc is not None:
            svc.stop()
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
