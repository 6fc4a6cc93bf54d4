"""`cerebra bench e2e` (`python -m cerebra.cli.bench_e2e`): end-to-end figures through the real processes.

- Observation-to-twist latency: a thin Sim proxy sits between the sim and the cerebellum and
  timestamps each observation as it hands it to the cerebellum and each twist as it arrives;
  realtime (the cerebellum's 10 Hz loop, rule brain asked at its default rate) and lockstep
  (a due brain request is awaited before the twist, so its tail includes brain round trips).
- Robots per machine: sim (realtime) + cerebellum pairs sharing one rule brain, added one at a
  time, each driving under an instruction; a count holds when no pair's cerebellum overruns
  (period > 1.5x nominal, its own counter) on more than 1 % of ticks and every sim publishes
  >= 9.5 observations/s.
- Observation stream bandwidth per robot: serialized bytes of StreamObservations messages with
  and without the camera frame, times the nominal 10 Hz (HTTP/2 framing adds a few per cent).

Progress on stdout; the last line is one JSON object. The machine is shared: the JSON also carries
the load average so a noisy neighbour shows.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import threading
import time
from concurrent import futures

import grpc

from cerebra.cli.bench_fleet import set_instruction
from cerebra.cli.evalmetrics import percentile
from cerebra.cli.procs import ProcessGroup, brain_process, cerebellum_process, sim_process
from cerebra.cli.promtext import OBSERVATIONS, OVERRUNS, TICK, scrape, value
from cerebra.v1 import sim_pb2, sim_pb2_grpc

HOST = "127.0.0.1"
INSTRUCTION = "go to the white cylinder"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="cerebra bench e2e", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="stage2")
    p.add_argument("--latency-s", type=float, default=15.0, help="wall seconds of the realtime latency run")
    p.add_argument("--lockstep-steps", type=int, default=300, help="control steps of the lockstep latency run")
    p.add_argument("--lockstep-brain-hz", type=float, default=2.0, help="brain rate in the lockstep run (eval default)")
    p.add_argument("--bandwidth-s", type=float, default=5.0, help="wall seconds of the bandwidth measurement")
    p.add_argument("--max-robots", type=int, default=12, help="stop ramping here")
    p.add_argument("--window-s", type=float, default=10.0, help="measurement window per robot count")
    p.add_argument("--warmup-s", type=float, default=3.0, help="settle time after a robot is added")
    p.add_argument("--brain-hz", type=float, default=0.2, help="each robot's brain rate in the ramp (the cerebellum's default)")
    p.add_argument("--overrun-share", type=float, default=0.01, help="overrun share that ends the ramp")
    p.add_argument("--skip", default="", help="comma list of parts to skip: latency, lockstep, robots, bandwidth")
    return p.parse_args(argv)


# ---------------------------------------------------------------------------------------------
# Processes


def metrics(base_url: str) -> dict:
    """One service's /metrics page (bench_fleet's parser: {(sample name, labels): value})."""
    return scrape(base_url + "/metrics")


# ---------------------------------------------------------------------------------------------
# Latency: a timestamping Sim proxy


class TimingProxy(sim_pb2_grpc.SimServicer):
    """Forwards the Sim service; records when each observation is handed on and when twists arrive."""

    def __init__(self, upstream: str) -> None:
        self.channel = grpc.insecure_channel(upstream)
        self.sim = sim_pb2_grpc.SimStub(self.channel)
        self._lock = threading.Lock()
        self.last_obs: tuple[int, float] | None = None  # (seq, monotonic when handed on)
        self.answered: set[int] = set()
        self.latencies_s: list[float] = []
        self.server = grpc.server(futures.ThreadPoolExecutor(max_workers=8))
        sim_pb2_grpc.add_SimServicer_to_server(self, self.server)
        self.port = self.server.add_insecure_port(f"{HOST}:0")
        from cerebra.common.grpc_util import add_health_and_reflection, set_serving

        health = add_health_and_reflection(self.server, ["cerebra.v1.Sim"])
        set_serving(health, ["cerebra.v1.Sim"])
        self.server.start()

    @property
    def addr(self) -> str:
        return f"{HOST}:{self.port}"

    def StreamObservations(self, request, context):  # noqa: N802
        upstream = self.sim.StreamObservations(request)
        context.add_callback(upstream.cancel)
        for obs in upstream:
            with self._lock:
                self.last_obs = (obs.seq, time.monotonic())
            yield obs

    def SendTwist(self, request, context):  # noqa: N802
        now = time.monotonic()
        with self._lock:
            last = self.last_obs
            if last is not None and last[0] not in self.answered:
                # The first twist after an observation answers it (later ones in the same period do not).
                self.answered.add(last[0])
                self.latencies_s.append(now - last[1])
        return self.sim.SendTwist(request, timeout=10)

    def Reset(self, request, context):  # noqa: N802
        return self.sim.Reset(request, timeout=60)

    def GetGroundTruth(self, request, context):  # noqa: N802
        return self.sim.GetGroundTruth(request, timeout=10)

    def GetArena(self, request, context):  # noqa: N802
        return self.sim.GetArena(request, timeout=10)

    def RequestFrames(self, request, context):  # noqa: N802
        return self.sim.RequestFrames(request, timeout=10)

    def stop(self) -> None:
        self.server.stop(0.5)
        self.channel.close()


def _pct(values: list[float], q: float) -> float:
    p = percentile(values, q)
    return math.nan if p is None else p


def keep_instructed(addr: str, text: str) -> None:
    """Set the instruction again once its task has ended (the rule brain said done at the target): a lockstep
    loop without an instruction idles the sim, and the run needs its steps."""
    import grpc

    from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

    with grpc.insecure_channel(addr) as ch:
        st = cerebellum_pb2_grpc.CerebellumStub(ch).GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=5)
    if not st.instruction:
        set_instruction(addr, text)


def latency_run(lockstep: bool, args: argparse.Namespace) -> dict[str, float]:
    """Observation -> twist through sim -> cerebellum (+ rule brain) -> sim."""
    tag = "lockstep" if lockstep else "realtime"
    with ProcessGroup() as group:
        svc, sim_addr, _ = sim_process("sim", clock=tag, seed=0, scenario=args.scenario)
        group.add(svc, wait_s=120)
        bsvc, brain_url = brain_process("rule")
        group.add(bsvc, wait_s=120)
        proxy = TimingProxy(sim_addr)
        try:
            hz = args.lockstep_brain_hz if lockstep else args.brain_hz
            csvc, cb_addr, cb_metrics = cerebellum_process("cerebellum", sim_addr=proxy.addr, brain_url=brain_url, brain_hz=hz, lockstep=lockstep)
            group.add(csvc, wait_s=60)
            time.sleep(1.0)
            with proxy._lock:
                proxy.latencies_s.clear()
            t0 = time.monotonic()
            set_instruction(cb_addr, INSTRUCTION)
            if lockstep:
                deadline = t0 + 300
                while len(proxy.latencies_s) < args.lockstep_steps and time.monotonic() < deadline:
                    time.sleep(0.05)
                    keep_instructed(cb_addr, INSTRUCTION)
            else:
                time.sleep(args.latency_s)
            wall = time.monotonic() - t0
            with proxy._lock:
                lat = [x * 1000.0 for x in proxy.latencies_s]
            m = metrics(cb_metrics)
        finally:
            proxy.stop()
    out = {
        f"e2e_{tag}_obs_to_twist_ms_p50": round(_pct(lat, 50), 2),
        f"e2e_{tag}_obs_to_twist_ms_p95": round(_pct(lat, 95), 2),
        f"e2e_{tag}_obs_to_twist_ms_max": round(max(lat) if lat else math.nan, 2),
        f"e2e_{tag}_twists": len(lat),
    }
    if lockstep:
        out["e2e_lockstep_steps_per_s"] = round(len(lat) / wall, 1) if wall > 0 else math.nan
    inner_n = value(m, "cerebra_cerebellum_obs_to_twist_seconds_count")
    if inner_n:
        out[f"e2e_{tag}_cerebellum_obs_to_twist_ms_mean"] = round(
            1000 * value(m, "cerebra_cerebellum_obs_to_twist_seconds_sum") / inner_n, 2)
    print(f"{tag}: obs->twist p50 {out[f'e2e_{tag}_obs_to_twist_ms_p50']} ms, "
          f"p95 {out[f'e2e_{tag}_obs_to_twist_ms_p95']} ms over {len(lat)} twists", flush=True)
    return out


# ---------------------------------------------------------------------------------------------
# Bandwidth


def bandwidth_run(args: argparse.Namespace) -> dict[str, float]:
    with ProcessGroup() as group:
        svc, sim_addr, _ = sim_process("sim", clock="realtime", seed=0, scenario=args.scenario)
        group.add(svc, wait_s=120)
        out = {}
        for omit in (False, True):
            total, n = 0, 0
            with grpc.insecure_channel(sim_addr) as ch:
                stream = sim_pb2_grpc.SimStub(ch).StreamObservations(
                    sim_pb2.StreamObservationsRequest(omit_image=omit))
                t0 = time.monotonic()
                for obs in stream:
                    total += obs.ByteSize()
                    n += 1
                    if time.monotonic() - t0 >= args.bandwidth_s:
                        break
                wall = time.monotonic() - t0
                stream.cancel()
            key = "obs_stream_no_image" if omit else "obs_stream"
            per_obs = total / max(n, 1)
            # At the nominal 10 Hz (a loaded machine publishes less often; the measured rate is reported).
            out[f"{key}_kB_per_s"] = round(per_obs * 10 / 1000, 1)
            out[f"{key}_bytes_per_obs"] = round(per_obs)
            out[f"{key}_measured_hz"] = round(n / wall, 2)
        print(f"bandwidth: {out['obs_stream_kB_per_s']} kB/s per robot with the camera "
              f"({out['obs_stream_bytes_per_obs']} B/obs), {out['obs_stream_no_image_kB_per_s']} kB/s without",
              flush=True)
    return out


# ---------------------------------------------------------------------------------------------
# Robots per machine


def robots_run(args: argparse.Namespace) -> dict:
    steps: list[dict] = []
    holds = 0
    with ProcessGroup() as group:
        bsvc, brain_url = brain_process("rule")
        group.add(bsvc, wait_s=120)
        robots: list[tuple[str, str]] = []  # (cerebellum metrics URL, sim metrics URL)
        for n in range(1, args.max_robots + 1):
            svc, sim_addr, sim_m = sim_process(f"sim{n}", clock="realtime", seed=n, scenario=args.scenario)
            group.add(svc, wait_s=120)
            csvc, cb_addr, cb_m = cerebellum_process(f"cb{n}", sim_addr=sim_addr, brain_url=brain_url, brain_hz=args.brain_hz, lockstep=False)
            group.add(csvc, wait_s=60)
            set_instruction(cb_addr, INSTRUCTION)
            robots.append((cb_m, sim_m))
            time.sleep(args.warmup_s)
            before = [(metrics(c), metrics(s)) for c, s in robots]
            t0 = time.monotonic()
            time.sleep(args.window_s)
            after = [(metrics(c), metrics(s)) for c, s in robots]
            wall = time.monotonic() - t0
            worst_overrun, worst_hz = 0.0, math.inf
            for (cb0, s0), (cb1, s1) in zip(before, after, strict=True):
                ticks = value(cb1, TICK + "_count") - value(cb0, TICK + "_count")
                over = value(cb1, OVERRUNS) - value(cb0, OVERRUNS)
                obs = value(s1, OBSERVATIONS) - value(s0, OBSERVATIONS)
                worst_overrun = max(worst_overrun, over / ticks if ticks else 1.0)
                worst_hz = min(worst_hz, obs / wall, ticks / wall)
            ok = worst_overrun <= args.overrun_share and worst_hz >= 9.5
            load = os.getloadavg()[0]
            steps.append({"robots": n, "worst_overrun_share": round(worst_overrun, 4),
                          "worst_rate_hz": round(worst_hz, 2), "holds": ok, "loadavg_1m": round(load, 2)})
            print(f"robots {n}: worst overrun share {worst_overrun:.3f}, worst rate {worst_hz:.2f} Hz, "
                  f"{'holds' if ok else 'does not hold'} (load {load:.1f})", flush=True)
            if not ok:
                break
            holds = n
    return {"e2e_robots_at_10hz": holds, "e2e_robots_max_tried": len(steps), "e2e_robot_steps": steps}


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    out: dict = {"e2e_cpu_count": os.cpu_count(), "e2e_loadavg_1m_start": round(os.getloadavg()[0], 2)}
    t0 = time.monotonic()
    if "latency" not in skip:
        out.update(latency_run(False, args))
    if "lockstep" not in skip:
        out.update(latency_run(True, args))
    if "bandwidth" not in skip:
        out.update(bandwidth_run(args))
    if "robots" not in skip:
        out.update(robots_run(args))
    out["e2e_wall_s"] = round(time.monotonic() - t0, 1)
    out["e2e_loadavg_1m_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
