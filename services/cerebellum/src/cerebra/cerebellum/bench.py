"""`cerebra bench cerebellum`: loop timing against the real realtime sim with a brain that takes 5 s
(an arm scenario, `--scenario lift`, runs the arm loop's bench instead: armbench.py).

Figures (last stdout line, JSON):
- tick_period_p99_err_ms: p99 of |tick period - 1/control_hz| while the brain is slow;
- obs_to_twist_p99_ms: p99 of observation received -> twist sent (SendTwist handed to gRPC), fresh
  observations (twist_ack_ms_p99: how long the sim then takes to acknowledge it);
- safety_check_ms_p50: median time of the footprint check on the scans of the run (static scan and
  the tracked moving obstacles; tracking_ms_p50: the scan's tracker update, once per scan);
- stop_ms_with_max_watchers: the slowest of 10 Stop calls to the loop's gRPC service while
  --max-watchers (default 32) WatchStatus streams are open (goal < 100 ms; one more watcher is refused).
The control loop runs in this process (as in the service); the sim and the slow brain are processes.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import TYPE_CHECKING

import numpy as np

from cerebra.common.arm import ARM
from cerebra.common.robot import MOBILE_BASE

from .benchprocs import sim_command
from .benchprocs import spawn as _spawn

if TYPE_CHECKING:
    from .loop import CerebellumLoop
    from .settings import CerebellumSettings


def _serve_slow_brain(delay_s: float) -> None:
    """A stand-in brain: answers every /act after `delay_s` with a forward action."""

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def do_POST(self) -> None:
            self.rfile.read(int(self.headers.get("Content-Length", 0)))
            time.sleep(delay_s)
            body = json.dumps({"action": {"linear_x": 0.2, "angular_z": 0.1}, "model": "bench-slow"}).encode()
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


def _serve_fake_sim() -> None:
    """A minimal Sim server: synthetic 10 Hz observations on a precise clock, twists acked at once.

    Isolates the cerebellum's own timing from the real sim's (whose physics thread shares a GIL
    with its gRPC handlers).
    """
    import math
    from concurrent import futures

    import cv2
    import grpc

    from cerebra.v1 import sim_pb2, sim_pb2_grpc

    jpeg = cv2.imencode(".jpg", np.full((240, 320, 3), 128, np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes()
    ang = np.arange(360) * math.pi / 180
    # A 4 x 4 m box around the robot plus one post ahead-left.
    with np.errstate(divide="ignore"):
        rx = np.where(np.cos(ang) != 0, 2.0 / np.abs(np.cos(ang)), np.inf)
        ry = np.where(np.sin(ang) != 0, 2.0 / np.abs(np.sin(ang)), np.inf)
    ranges = np.minimum(rx, ry)
    ranges[20:30] = 0.8
    latest: dict = {"obs": None}
    cond = threading.Condition()

    def publisher() -> None:
        t0, seq = time.monotonic(), 0
        while True:
            seq += 1
            t = seq * 0.1
            delay = t0 + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            obs = sim_pb2.Observation(sim_time=t, seq=seq, episode_id="bench")
            obs.frame.jpeg, obs.frame.width, obs.frame.height, obs.frame.stamp = jpeg, 320, 240, t
            sc = obs.scan
            sc.angle_min, sc.angle_increment, sc.stamp = 0.0, math.pi / 180, t
            sc.range_min, sc.range_max = MOBILE_BASE.range_min, MOBILE_BASE.range_max
            sc.angle_max = 359 * math.pi / 180
            sc.ranges.extend(ranges.tolist())
            with cond:
                latest["obs"] = obs
                cond.notify_all()

    class Sim(sim_pb2_grpc.SimServicer):
        def StreamObservations(self, request, context):  # noqa: N802
            last = None
            while context.is_active():
                with cond:
                    cond.wait_for(lambda prev=last: latest["obs"] is not prev, timeout=0.5)
                    obs = latest["obs"]
                if obs is not None and obs is not last:
                    last = obs
                    yield obs

        def SendTwist(self, request, context):  # noqa: N802
            return sim_pb2.TwistAck(linear_x=request.linear_x, angular_z=request.angular_z)

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    sim_pb2_grpc.add_SimServicer_to_server(Sim(), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    threading.Thread(target=publisher, daemon=True).start()
    print(f"gRPC listening on 127.0.0.1:{port}", flush=True)
    server.wait_for_termination()


def _stop_ms_with_max_watchers(loop: CerebellumLoop, cfg: CerebellumSettings, calls: int = 10) -> float:
    """The slowest Stop while the watcher cap is reached (the service's own server and pool)."""
    import grpc

    from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

    from .server import build_grpc_server

    server, _health = build_grpc_server(loop, cfg)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    stub = cerebellum_pb2_grpc.CerebellumStub(channel)
    watches = [stub.WatchStatus(cerebellum_pb2.WatchStatusRequest()) for _ in range(cfg.max_watchers)]
    try:
        for w in watches:
            next(w)
        try:
            next(stub.WatchStatus(cerebellum_pb2.WatchStatusRequest(), timeout=5))
            print("warning: a watcher beyond the cap was accepted")
        except grpc.RpcError as err:
            print(f"watcher {cfg.max_watchers + 1}: {err.code().name}")
        worst = 0.0
        for _ in range(calls):
            t0 = time.perf_counter()
            stub.Stop(cerebellum_pb2.StopRequest(), timeout=3)
            worst = max(worst, time.perf_counter() - t0)
        return worst * 1000.0
    finally:
        for w in watches:
            w.cancel()
        channel.close()
        server.stop(grace=None)


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="cerebra bench cerebellum")
    ap.add_argument("--duration", type=float, default=30.0, help="measured seconds (after 2 s warm-up)")
    ap.add_argument("--brain-delay", type=float, default=None,
                    help="seconds the brain takes per request (default 5; an arm scenario 0.2)")
    ap.add_argument("--scenario", default="stage2", help="a mobile-base scenario, or an arm one "
                    f"({', '.join(ARM.scenarios)}: the arm loop at its own rate against the realtime arm sim)")
    ap.add_argument("--fake-sim", action="store_true",
                    help="a minimal synthetic sim instead of cerebra-sim (isolates the cerebellum's timing)")
    ap.add_argument("--serve-brain", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--serve-fake-sim", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scenario in ARM.scenarios:
        from .armbench import run

        print(json.dumps(run(args.scenario, args.duration, 0.2 if args.brain_delay is None else args.brain_delay)))
        return 0
    if args.brain_delay is None:
        args.brain_delay = 5.0
    if args.serve_brain:
        _serve_slow_brain(args.brain_delay)
        return 0
    if args.serve_fake_sim:
        _serve_fake_sim()
        return 0

    from cerebra.common.grpc_util import wait_for_serving
    from cerebra.v1 import sim_pb2, sim_pb2_grpc

    from .loop import CerebellumLoop, tune_interpreter
    from .safety import check_twist, moving_clearance
    from .settings import CerebellumSettings
    from .tracking import Motion, Tracker

    sim_cmd = sim_command()
    if args.fake_sim:
        sim, m = _spawn([sys.executable, "-m", "cerebra.cerebellum.bench", "--serve-fake-sim"],
                        r"gRPC listening on [^ ]+:(\d+)", "stdout")
    else:
        sim, m = _spawn([sim_cmd, "--host", "127.0.0.1", "--grpc-port", "0", "--metrics-port", "0", "--clock",
                         "realtime", "--scenario", args.scenario], r"gRPC listening on [^ ]+:(\d+)", "stderr")
    sim_addr = f"127.0.0.1:{m.group(1)}"
    brain, bm = _spawn([sys.executable, "-m", "cerebra.cerebellum.bench", "--serve-brain", "--brain-delay",
                        str(args.brain_delay)], r"listening on (\d+)", "stdout")
    loop = None
    try:
        import grpc
        if not args.fake_sim:
            wait_for_serving(sim_addr, timeout_s=60)
            sim_pb2_grpc.SimStub(grpc.insecure_channel(sim_addr)).Reset(
                sim_pb2.ResetRequest(scenario=args.scenario, seed=0))
        cfg = CerebellumSettings(sim_addr=sim_addr, brain_url=f"http://127.0.0.1:{bm.group(1)}",
                                 brain_timeout_s=args.brain_delay + 5, action_freshness_s=args.brain_delay + 6)
        loop = CerebellumLoop(cfg, record=True).start()
        tune_interpreter()   # as the service does
        loop.set_instruction("go to the white cylinder")
        print(f"running {args.duration:.0f} s against the {'fake' if args.fake_sim else 'realtime'} sim, "
              f"brain {args.brain_delay:g} s/request",
              flush=True)
        time.sleep(2.0 + args.duration)
        recs = [r for r in loop.recorder.records if r.start >= loop.recorder.records[0].start + 2.0] if loop.recorder.records else []
        brain_requests = loop.brain.stats.requests
        stop_ms = _stop_ms_with_max_watchers(loop, cfg)
    finally:
        if loop is not None:
            loop.stop(send_stop=True)
        brain.terminate()
        sim.terminate()
        brain.wait(10)
        sim.wait(15)
    if len(recs) < 10:
        raise SystemExit("too few ticks recorded")
    period = 1.0 / cfg.control_hz
    periods = np.diff([r.start for r in recs])
    period_err_ms = [abs(p - period) * 1000 for p in periods]
    o2t_ms = [(r.sent - r.obs_recv) * 1000 for r in recs if r.fresh_obs]
    scans = [(r.scan, r.pose) for r in recs if r.scan is not None][:300]
    v, w = MOBILE_BASE.max_lin, MOBILE_BASE.max_ang
    twists = [(v, 0.0), (0.2, 0.8), (-v, 0.0), (0.0, w)]
    check_ms, track_ms, tracker = [], [], Tracker()
    for s, pose in scans:
        t0 = time.perf_counter()
        motion = tracker.update(s.ranges, s.unit_vectors(), pose, s.stamp) if pose is not None else Motion()
        track_ms.append((time.perf_counter() - t0) * 1000)
        for v, w in twists:
            t0 = time.perf_counter()
            check_twist(v, w, s.points, cfg.safety_horizon_s, cfg.safety_step_s, cfg.safety_margin_m)
            moving_clearance(v, w, motion.points, motion.velocities, cfg.moving_horizon_s, cfg.safety_step_s)
            check_ms.append((time.perf_counter() - t0) * 1000)
    compute_ms = [r.compute_s * 1000 for r in recs]
    ack_ms = [a * 1000 for a in loop.twist.acks_s[len(loop.twist.acks_s) - len(recs):]]
    sources: dict[str, int] = {}
    for r in recs:
        sources[r.source] = sources.get(r.source, 0) + 1
    print(f"ticks {len(recs)}, fresh observations {len(o2t_ms)}, brain requests {brain_requests}, "
          f"sources {sources}")
    print(f"tick period error ms: p50 {_pct(period_err_ms, 50):.3f} p99 {_pct(period_err_ms, 99):.3f} "
          f"max {max(period_err_ms):.3f}")
    print(f"obs->twist ms: p50 {_pct(o2t_ms, 50):.3f} p99 {_pct(o2t_ms, 99):.3f}; "
          f"tick compute ms p50 {_pct(compute_ms, 50):.3f} p99 {_pct(compute_ms, 99):.3f}; "
          f"SendTwist ack after ms p50 {_pct(ack_ms, 50):.3f} p99 {_pct(ack_ms, 99):.3f}")
    print(f"Stop with {cfg.max_watchers} watchers open: slowest of 10 {stop_ms:.3f} ms")
    print(json.dumps({
        "tick_period_p99_err_ms": round(_pct(period_err_ms, 99), 3),
        "obs_to_twist_p99_ms": round(_pct(o2t_ms, 99), 3),
        "safety_check_ms_p50": round(_pct(check_ms, 50), 4),
        "safety_check_ms_p99": round(_pct(check_ms, 99), 4),
        "tracking_ms_p50": round(_pct(track_ms, 50), 4),
        "twist_ack_ms_p99": round(_pct(ack_ms, 99), 3),
        "stop_ms_with_max_watchers": round(stop_ms, 3),
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
