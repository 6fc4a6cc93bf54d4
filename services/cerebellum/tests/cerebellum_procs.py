"""Real processes for the cerebellum's integration tests: cerebra-sim, the fake brain, cerebra-cerebellum."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import grpc

from cerebra.common.grpc_util import wait_for_serving
from cerebra.common.net import free_port
from cerebra.common.polling import deadline_scale
from cerebra.common.procs import ServiceProcess, console_script
from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2, sim_pb2_grpc

HERE = Path(__file__).parent


@dataclass
class Proc:
    """A started process (the one launcher: cerebra.common.procs.ServiceProcess) and every line it printed."""

    svc: ServiceProcess
    port: int
    lines: list[str] = field(default_factory=list)
    metrics_port: int = 0

    @property
    def proc(self) -> subprocess.Popen:
        assert self.svc.proc is not None
        return self.svc.proc

    @property
    def target(self) -> str:
        return f"127.0.0.1:{self.port}"

    def stop(self, sig_kill: bool = False, timeout: float = 15.0) -> int | None:
        if self.proc.poll() is None:
            (self.proc.kill if sig_kill else self.proc.terminate)()
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.svc.signal(signal.SIGKILL)
            return self.proc.wait(5)

    def log(self) -> str:
        return "".join(self.lines[-60:])


def _start(argv: list[str], pattern: str, env: dict | None = None, timeout_s: float = 60.0) -> tuple[Proc, list[int]]:
    """Start `argv` on port 0 and read its ports back from the line matching `pattern` (groups: ports)."""
    names = [f"p{i}" for i in range(re.compile(pattern).groups)]
    named = pattern
    for n in names:
        named = named.replace("(\\d+)", f"(?P<{n}>\\d+)", 1)
    lines: list[str] = []
    svc = ServiceProcess(Path(argv[0]).name if argv[0] != sys.executable else Path(argv[1]).stem, argv,
                         env={"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(env or {})},
                         announce=re.compile(named), on_line=lines.append)
    svc.start()
    try:
        ports = svc.wait_ports(timeout_s)
    except BaseException as err:
        svc.stop(5)
        raise AssertionError(f"{argv[0]} did not start:\n{svc.output(60)}") from err
    return Proc(svc, ports[names[0]], lines), [ports[n] for n in names]


def start_sim(*args: str, port: int = 0) -> Proc:
    p, m = _start([console_script("cerebra-sim"), "--host", "127.0.0.1", "--grpc-port", str(port), "--metrics-port", "0",
                   *args], r"gRPC listening on [^ ]+:(\d+) .* metrics on [^ ]+:(\d+)")
    p.metrics_port = m[1]
    wait_for_serving(p.target, timeout_s=60 * deadline_scale())
    return p


def start_brain(mode: str, delay: float = 0.0, seed: int = 0, status: int = 500) -> Proc:
    p, _ = _start([sys.executable, str(HERE / "cerebellum_fake_brain.py"), "--mode", mode, "--delay", str(delay),
                   "--seed", str(seed), "--status", str(status)], r"listening on (\d+)")
    return p


def brain_stats(brain: Proc) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{brain.port}/stats", timeout=5) as r:
        return json.loads(r.read())


def start_cerebellum(sim: Proc | None, brain: Proc | None, *args: str, brain_url: str | None = None,
                     argv0: list[str] | None = None) -> Proc:
    """cerebra-cerebellum (or `argv0` in its place); sim None = a sim address nobody listens on."""
    if brain_url is None:
        brain_url = f"http://127.0.0.1:{brain.port}" if brain else ""
    sim_addr = sim.target if sim else f"127.0.0.1:{free_port()}"
    p, m = _start([*(argv0 or [console_script("cerebra-cerebellum")]), "--host", "127.0.0.1", "--grpc-port", "0",
                   "--metrics-port", "0", "--sim-addr", sim_addr, "--brain-url", brain_url, *args],
                  r"cerebellum up: gRPC [^ ]+:(\d+), metrics (\d+)")
    p.metrics_port = m[1]
    wait_for_serving(p.target, timeout_s=30 * deadline_scale())
    return p


def sim_stub(sim: Proc) -> sim_pb2_grpc.SimStub:
    return sim_pb2_grpc.SimStub(grpc.insecure_channel(sim.target))


def cb_stub(cb: Proc) -> cerebellum_pb2_grpc.CerebellumStub:
    return cerebellum_pb2_grpc.CerebellumStub(grpc.insecure_channel(cb.target))


def metrics_text(cb: Proc) -> str:
    with urllib.request.urlopen(f"http://127.0.0.1:{cb.metrics_port}/metrics", timeout=5) as r:
        return r.read().decode()


def settled_status(cb: Proc) -> cerebellum_pb2.Status:
    """The status once the loop has ticked on the Stop (so it has collected every answer)."""
    c = cb_stub(cb)
    deadline = time.monotonic() + 10
    while True:
        st = c.GetStatus(cerebellum_pb2.GetStatusRequest())
        if (st.source == cerebellum_pb2.STOP and not st.instruction) or time.monotonic() > deadline:
            return st
        time.sleep(0.05)


def run_episode(sim: Proc, cb: Proc, scenario: str, seed: int, sim_seconds: float,
                text: str = "go to the white cylinder", stop_on_reach: bool = False) -> sim_pb2.GroundTruth:
    """Lockstep episode as the evaluator runs it: Stop -> Reset -> SetInstruction -> poll ground truth -> Stop."""
    s, c = sim_stub(sim), cb_stub(cb)
    c.Stop(cerebellum_pb2.StopRequest())
    time.sleep(0.05)
    episode = s.Reset(sim_pb2.ResetRequest(scenario=scenario, seed=seed)).episode_id
    # Instruct only once the cerebellum has the new episode's first observation (else its first
    # tick would act on the previous episode's last one).
    deadline = time.monotonic() + 30
    while c.GetStatus(cerebellum_pb2.GetStatusRequest()).episode_id != episode:
        assert time.monotonic() < deadline, f"the cerebellum never saw episode {episode}:\n{cb.log()}"
        time.sleep(0.02)
    c.SetInstruction(cerebellum_pb2.SetInstructionRequest(text=text))
    deadline = time.monotonic() + 300
    while True:
        gt = s.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
        if gt.sim_time >= sim_seconds or gt.collisions or (stop_on_reach and gt.reached):
            break
        assert time.monotonic() < deadline, f"episode stalled at sim time {gt.sim_time}:\n{cb.log()}"
        time.sleep(0.05)
    c.Stop(cerebellum_pb2.StopRequest())
    return gt
