"""`cerebra bench fleet --robots N`: how many robots one machine carries.

Runs one rule brain and ramps up sim (realtime clock) + cerebellum pairs, the same
processes a Kubernetes robot pod runs, each driving toward the target under an
instruction. At every step it measures, over a window, each process's CPU (from
/proc via psutil), the cerebellum's tick period histogram and overrun counter (its
/metrics), and the sims' observation rate, and reports per-robot cost and the first
robot count at which control ticks overrun (period > 1.5x nominal, the cerebellum's
own definition). Progress lines on stdout; the last line is one JSON object.

The figures are only as quiet as the machine: the JSON carries the whole machine's
CPU use during each window next to ours, so a noisy neighbour shows.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import psutil

from cerebra.cli.procs import ProcessGroup, ServiceProcess, brain_process, cerebellum_process, http_ok, sim_process
from cerebra.cli.promtext import (
    BRAIN_LATENCY,
    BRAIN_REQUESTS,
    COMPUTE,
    OBS_TO_TWIST,
    OBSERVATIONS,
    OVERRUNS,
    RTF,
    TICK,
    buckets,
    diff_buckets,
    merge_buckets,
    quantile,
    scrape,
    value,
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="cerebra bench fleet", description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=4, help="largest number of sim+cerebellum pairs (default 4)")
    p.add_argument("--steps", default="", help="robot counts to measure, e.g. 1,2,4,6 (default: doubling up to --robots)")
    p.add_argument("--window-s", type=float, default=15.0, help="measurement window per step, s")
    p.add_argument("--warmup-s", type=float, default=4.0, help="settle time after robots are added, s")
    p.add_argument("--scenario", default="stage2", help="sim scenario (each robot gets its own seed)")
    p.add_argument("--instruction", default="go to the white cylinder", help="instruction set on every robot")
    p.add_argument("--brain-hz", type=float, default=0.2, help="each cerebellum's brain request rate (the cerebellum's default 0.2); the rule brain answers with "
                   "1 s plans that are refilled at half, so it is asked ~2 Hz whatever this says")
    p.add_argument("--overrun-threshold", type=float, default=0.01,
                   help="share of overrun ticks that counts as 'overruns started' (default 1%%)")
    p.add_argument("--stop-overrun", type=float, default=0.25,
                   help="stop ramping once this share of ticks overruns (default 25%%)")
    p.add_argument("--ready-timeout", type=float, default=120.0, help="seconds a process may take to become ready")
    args = p.parse_args(argv)
    if args.robots < 1:
        p.error("--robots must be at least 1")
    args.step_list = parse_steps(args.steps, args.robots)
    return args


def parse_steps(text: str, robots: int) -> list[int]:
    if text.strip():
        steps = sorted({int(s) for s in text.split(",") if s.strip()})
        if not steps or steps[0] < 1 or steps[-1] > robots:
            raise SystemExit(f"--steps must lie in 1..{robots}")
        return steps
    steps, k = [], 1
    while k < robots:
        steps.append(k)
        k *= 2
    return [*steps, robots]


# --- the processes -------------------------------------------------------------------------

@dataclass
class Robot:
    index: int
    sim: ServiceProcess
    cerebellum: ServiceProcess
    sim_metrics: str
    cerebellum_metrics: str
    cerebellum_addr: str


@dataclass
class Fleet:
    args: argparse.Namespace
    group: ProcessGroup
    brain: ServiceProcess | None = None
    brain_url: str = ""
    robots: list[Robot] = field(default_factory=list)

    def start_brain(self) -> None:
        brain, self.brain_url = brain_process("rule")
        self.brain = self.group.add(brain, wait_s=self.args.ready_timeout)

    def add_robots(self, count: int) -> list[Robot]:
        """Start `count` more pairs: all sims at once, then all cerebellums, then wait for every one."""
        new: list[Robot] = []
        for _ in range(count):
            i = len(self.robots) + len(new)
            sim, sim_addr, sim_metrics = sim_process(f"sim-{i}", clock="realtime", scenario=self.args.scenario,
                                                     seed=i)
            cereb, cb_addr, cmetrics = cerebellum_process(f"cerebellum-{i}", sim_addr=sim_addr,
                                                          brain_url=self.brain_url, brain_hz=self.args.brain_hz,
                                                          lockstep=False)
            cereb.ready = _readyz(cmetrics)  # ready = connected to its sim
            new.append(Robot(i, sim, cereb, f"{sim_metrics}/metrics", f"{cmetrics}/metrics", cb_addr))
        for r in new:
            self._start(r.sim)
        for r in new:
            r.sim.wait_ready(self.args.ready_timeout)
        for r in new:
            self._start(r.cerebellum)
        for r in new:
            r.cerebellum.wait_ready(self.args.ready_timeout)
            set_instruction(r.cerebellum_addr, self.args.instruction)
        self.robots += new
        return new

    def _start(self, svc: ServiceProcess) -> None:
        svc.log = self.group.log
        self.group.services.append(svc)
        svc.start()


def _readyz(metrics_url: str) -> Callable[[], bool]:
    return lambda: http_ok(f"{metrics_url}/readyz")


def set_instruction(addr: str, text: str) -> None:
    import grpc

    from cerebra.common.grpc_util import call_with_retry
    from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

    with grpc.insecure_channel(addr) as ch:
        stub = cerebellum_pb2_grpc.CerebellumStub(ch)
        call_with_retry(lambda: stub.SetInstruction(cerebellum_pb2.SetInstructionRequest(text=text), timeout=5))


def cpu_seconds(proc: psutil.Process) -> float:
    """CPU of the process and of its children, live ones included (the brain's forked workers:
    cpu_times() counts a child only once it has exited and been waited for)."""
    t = proc.cpu_times()
    total = t.user + t.system + t.children_user + t.children_system
    for child in proc.children(recursive=True):
        try:
            c = child.cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += c.user + c.system
    return total


def machine_busy_s(t) -> float:
    """CPU seconds the whole machine was busy (guest time is already inside user on Linux)."""
    return sum(getattr(t, f, 0.0) for f in ("user", "nice", "system", "irq", "softirq", "steal"))


def rss_mb(proc: psutil.Process) -> float:
    return proc.memory_info().rss / 2**20


# --- one measurement window ---------------------------------------------------------------

def _pid(svc: ServiceProcess) -> int:
    assert svc.proc is not None, f"{svc.name} was not started"
    return svc.proc.pid


def measure(fleet: Fleet, window_s: float, control_hz: float = 10.0) -> dict:
    procs = {"brain": [psutil.Process(fleet.brain.proc.pid)]} if fleet.brain and fleet.brain.proc else {}
    procs["sim"] = [psutil.Process(_pid(r.sim)) for r in fleet.robots]
    procs["cerebellum"] = [psutil.Process(_pid(r.cerebellum)) for r in fleet.robots]

    def snap() -> tuple[float, dict, list, list, dict]:
        cpu = {k: [cpu_seconds(p) for p in ps] for k, ps in procs.items()}
        return time.monotonic(), cpu, [scrape(r.cerebellum_metrics) for r in fleet.robots], \
            [scrape(r.sim_metrics) for r in fleet.robots], scrape(f"{fleet.brain_url}/metrics")

    machine_t0 = psutil.cpu_times()
    t0, cpu0, c0, s0, b0 = snap()
    time.sleep(window_s)
    t1, cpu1, c1, s1, b1 = snap()
    machine_t1 = psutil.cpu_times()
    dt = t1 - t0
    busy = machine_busy_s(machine_t1) - machine_busy_s(machine_t0)

    def cores(kind: str) -> list[float]:
        return [(b - a) / dt for a, b in zip(cpu0[kind], cpu1[kind], strict=True)]

    ticks = [value(b, TICK + "_count") - value(a, TICK + "_count") for a, b in zip(c0, c1, strict=True)]
    overruns = [value(b, OVERRUNS) - value(a, OVERRUNS) for a, b in zip(c0, c1, strict=True)]
    period = merge_buckets([diff_buckets(buckets(a, TICK), buckets(b, TICK)) for a, b in zip(c0, c1, strict=True)])
    compute = merge_buckets([diff_buckets(buckets(a, COMPUTE), buckets(b, COMPUTE)) for a, b in zip(c0, c1, strict=True)])
    o2t = merge_buckets([diff_buckets(buckets(a, OBS_TO_TWIST), buckets(b, OBS_TO_TWIST))
                         for a, b in zip(c0, c1, strict=True)])
    obs = [(value(b, OBSERVATIONS) - value(a, OBSERVATIONS)) / dt for a, b in zip(s0, s1, strict=True)]
    rtf = [value(b, RTF) for b in s1]
    sim_c, cbl_c = cores("sim"), cores("cerebellum")
    brain_c = cores("brain")[0] if "brain" in procs else 0.0
    n = len(fleet.robots)
    total_ticks = sum(ticks)
    brain_rps = (value(b1, BRAIN_REQUESTS) - value(b0, BRAIN_REQUESTS)) / dt
    brain_lat = diff_buckets(buckets(b0, BRAIN_LATENCY), buckets(b1, BRAIN_LATENCY))

    def ms(x: float | None) -> float | None:
        return None if x is None else round(x * 1000, 2)

    return {
        "robots": n,
        "window_s": round(dt, 2),
        "sim_cpu_cores": round(sum(sim_c) / n, 4),
        "cerebellum_cpu_cores": round(sum(cbl_c) / n, 4),
        "robot_cpu_cores": round((sum(sim_c) + sum(cbl_c)) / n, 4),
        "brain_cpu_cores": round(brain_c, 4),
        "brain_requests_per_s": round(brain_rps, 3),
        "brain_cpu_ms_per_request": round(brain_c / brain_rps * 1000, 1) if brain_rps > 0 else None,
        "brain_latency_p99_ms": ms(quantile(brain_lat, 0.99)),
        "fleet_cpu_cores": round(sum(sim_c) + sum(cbl_c) + brain_c, 3),
        "machine_busy_cores": round(busy / dt, 3),
        "sim_rss_mb": round(sum(rss_mb(p) for p in procs["sim"]) / n, 1),
        "cerebellum_rss_mb": round(sum(rss_mb(p) for p in procs["cerebellum"]) / n, 1),
        "brain_rss_mb": round(rss_mb(procs["brain"][0]), 1) if "brain" in procs else None,
        "tick_hz": round(total_ticks / dt / n, 2),
        "tick_hz_min": round(min(ticks) / dt, 2),
        "overrun_ratio": round(sum(overruns) / total_ticks, 4) if total_ticks else None,
        "overrun_ratio_worst": round(max(o / t if t else 1.0 for o, t in zip(overruns, ticks, strict=True)), 4),
        "tick_period_p50_ms": ms(quantile(period, 0.5)),
        "tick_period_p99_ms": ms(quantile(period, 0.99)),
        "tick_compute_p99_ms": ms(quantile(compute, 0.99)),
        "obs_to_twist_p99_ms": ms(quantile(o2t, 0.99)),
        "obs_hz": round(sum(obs) / n, 2),
        "sim_rtf_min": round(min(rtf), 3) if rtf else None,
        "control_hz": control_hz,
    }


def overran(step: dict, threshold: float) -> bool:
    ratio = step["overrun_ratio"]
    return ratio is None or ratio > threshold or step["tick_hz_min"] < 0.9 * step["control_hz"]


def lost_realtime(step: dict) -> bool:
    """The sims no longer keep up with the wall clock (physics or observations fall behind)."""
    rtf, obs = step["sim_rtf_min"], step["obs_hz"]
    return (rtf is not None and rtf < 0.95) or obs < 0.9 * step["control_hz"]


def summarise(steps: list[dict], args: argparse.Namespace) -> dict:
    """The figures docs/scaling.md quotes, from the steps without overruns."""
    start = next((s["robots"] for s in steps if overran(s, args.overrun_threshold)), None)
    behind = next((s["robots"] for s in steps if lost_realtime(s)), None)
    clean = [s for s in steps if not overran(s, args.overrun_threshold)] or steps[:1]
    per_robot = max(s["robot_cpu_cores"] for s in clean)  # the worst clean step: conservative
    ncpu = os.cpu_count() or 1
    per_req = [s["brain_cpu_ms_per_request"] for s in steps if s["brain_cpu_ms_per_request"] is not None]
    return {
        "fleet_robots_measured": [s["robots"] for s in steps],
        "fleet_overruns_start_robots": start,
        "fleet_sim_behind_realtime_robots": behind,
        "fleet_overrun_ratio_by_robots": {str(s["robots"]): s["overrun_ratio"] for s in steps},
        "fleet_max_clean_robots": max((s["robots"] for s in clean if not overran(s, args.overrun_threshold)), default=0),
        "fleet_robot_cpu_cores": per_robot,
        "fleet_sim_cpu_cores": max(s["sim_cpu_cores"] for s in clean),
        "fleet_cerebellum_cpu_cores": max(s["cerebellum_cpu_cores"] for s in clean),
        "fleet_brain_cpu_cores_at_max": steps[-1]["brain_cpu_cores"],
        "fleet_brain_cpu_ms_per_request": statistics.median(per_req) if per_req else None,
        "fleet_robot_rss_mb": round(max(s["sim_rss_mb"] + s["cerebellum_rss_mb"] for s in steps), 1),
        "fleet_tick_period_p99_ms_clean": max((s["tick_period_p99_ms"] or 0) for s in clean),
        "fleet_machine_cores": ncpu,
        "fleet_projected_robots_per_core": round(1.0 / per_robot, 1) if per_robot > 0 else None,
        "fleet_steps": steps,
    }


def row(s: dict) -> str:
    def f(x: object, spec: str) -> str:
        return "-" if x is None else format(x, spec)

    return (f"{s['robots']:>6} {s['robot_cpu_cores']:>9.3f} {s['sim_cpu_cores']:>7.3f} {s['cerebellum_cpu_cores']:>7.3f} "
            f"{s['brain_cpu_cores']:>6.3f} {s['machine_busy_cores']:>8.2f} {s['tick_hz']:>6.2f} "
            f"{f(s['overrun_ratio'], '>8.2%')} {f(s['tick_period_p99_ms'], '>8.1f')} {f(s['obs_hz'], '>6.2f')} "
            f"{f(s['sim_rtf_min'], '>6.3f')}")


HEADER = (f"{'robots':>6} {'cpu/robot':>9} {'sim':>7} {'cbl':>7} {'brain':>6} {'machine':>8} {'tickHz':>6} "
          f"{'overrun':>8} {'p99 ms':>8} {'obsHz':>6} {'rtfMin':>6}")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    log = tempfile.NamedTemporaryFile("w+", prefix="cerebra-bench-fleet-", suffix=".log", delete=False)
    print(f"fleet bench: steps {args.step_list}, window {args.window_s:.0f}s, {args.scenario}, "
          f"brain rule @ {args.brain_hz} Hz per robot, {os.cpu_count()} cores; service logs: {log.name}", flush=True)
    print("cpu columns are cores (1.0 = one core busy); machine = whole machine incl. other users", flush=True)
    steps: list[dict] = []
    try:
        with log, ProcessGroup(log=log) as group:
            fleet = Fleet(args, group)
            fleet.start_brain()
            print(HEADER, flush=True)
            for k in args.step_list:
                fleet.add_robots(k - len(fleet.robots))
                time.sleep(args.warmup_s)
                step = measure(fleet, args.window_s)
                steps.append(step)
                print(row(step), flush=True)
                if step["overrun_ratio"] is not None and step["overrun_ratio"] > args.stop_overrun:
                    print(f"stopping: {step['overrun_ratio']:.0%} of ticks overran at {k} robots", flush=True)
                    break
    except (RuntimeError, TimeoutError) as err:
        print(f"fleet bench failed: {err} (service logs: {log.name})", file=sys.stderr)
        return 1
    result = summarise(steps, args)
    start = result["fleet_overruns_start_robots"]
    print(f"per robot: {result['fleet_robot_cpu_cores']:.3f} cores (sim {result['fleet_sim_cpu_cores']:.3f}, "
          f"cerebellum {result['fleet_cerebellum_cpu_cores']:.3f}), {result['fleet_robot_rss_mb']:.0f} MB RSS; "
          f"overruns start: {start if start else f'not within {steps[-1]['robots']} robots'}", flush=True)
    os.unlink(log.name)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
