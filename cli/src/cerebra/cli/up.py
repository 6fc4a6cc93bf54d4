"""`cerebra up`: sim, brain, cerebellum and gateway as local processes (no Docker).

Starts them in that order, waits until each is healthy, prints the URLs, and
supervises them: a child that dies, or whose liveness probe (does it answer
its health endpoint at all?) keeps failing for `--hang-restart-s` (a hung or
SIGSTOPped process), is restarted on the same ports after a backoff (1 s, 2 s,
4 s, ... up to 30 s; reset once it stayed up for 60 s), and the stack gives up
only after `--max-restarts` failures in a row. The children die with `up`
(SIGTERM on its death, even by SIGKILL: cerebra.common.procs). On
Ctrl-C or SIGTERM it first tells the cerebellum to Stop (the robot stops),
then stops the gateway, cerebellum (whose SIGTERM sends a stop twist), brain
and sim, in that order. `--state-file` gets each child's pid, ports, URLs and
argv (rewritten after every restart, removed on exit). An arm scenario
(`--scenario lift`, stack, pick_place_can) starts the arm sim and a brain told
it drives the arm (cerebra.cli.up_robot; no brain unless `--backend`).
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import socket
import sys
import tempfile
import threading
import time

from cerebra.cli.procs import (
    ProcessGroup,
    ServiceProcess,
    brain_ready,
    console_script,
    free_port,
    grpc_ok,
    http_ok,
)
from cerebra.cli.up_robot import UpConfigError, choose, scenario_help
from cerebra.cli.up_state import Child, say, stop_robot, write_state
from cerebra.common import brains
from cerebra.common.procs import grpc_answers, http_answers

__all__ = ["Child", "add_parser", "build_children", "run", "stop_robot", "write_state"]
BACKENDS = (*brains.BACKENDS, brains.NO_BRAIN)
STABLE_S = 60.0
MAX_BACKOFF_S = 30.0
PROBE_PERIOD_S = 1.0  # liveness probe of each running child


class Shutdown(BaseException):
    """Raised from the signal handler so a blocking start-up wait ends at once."""


def add_parser(p: argparse.ArgumentParser, name: str) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = ("Ports: 0 picks a free port. Services also read their own env settings (SIM_*, BRAIN_*, VLA_*,\n"
                "CEREBELLUM_*, GATEWAY_*); flags given here win. Extra flags go through --sim-arg=--camera-hz=5,\n"
                "--brain-arg=..., --cerebellum-arg=..., --gateway-arg=... (repeatable).")
    g = p.add_argument_group("stack")
    g.add_argument("--backend", default=None, choices=BACKENDS,
                   help="brain backend (default: VLA_BACKEND, else nav; for an arm scenario none, and only "
                        "lerobot, adversarial or none; 'none' = no brain, cerebellum fallback only)")
    g.add_argument("--sim-clock", default="realtime", choices=("realtime", "lockstep"),
                   help="sim clock; lockstep also runs the cerebellum with --lockstep")
    g.add_argument("--scenario", default=None, help=scenario_help())
    g.add_argument("--seed", type=int, default=None, help="seed of the first episode")
    g.add_argument("--brain-hz", type=float, default=None, help="cerebellum's brain request rate (default 0.2)")
    g.add_argument("--gateway-token", default=None, help="GATEWAY_TOKEN for the gateway (default: env)")
    g.add_argument("--gateway-host", default="127.0.0.1",
                   help="address the gateway binds (0.0.0.0 to reach it from other machines); "
                        "sim, brain and cerebellum stay on 127.0.0.1")
    ports = p.add_argument_group("ports (0 = pick a free one)")
    for flag, default in (("--sim-port", 50051), ("--sim-metrics-port", 9101), ("--brain-port", 8000),
                          ("--cerebellum-port", 50052), ("--cerebellum-metrics-port", 9102),
                          ("--gateway-port", 8080)):
        ports.add_argument(flag, type=int, default=default, help=f"default {default}")
    sup = p.add_argument_group("supervision")
    sup.add_argument("--state-file", default=None, help="write JSON with pids, ports and URLs once healthy")
    sup.add_argument("--no-restart", action="store_true", help="do not restart a child that dies; stop the stack")
    sup.add_argument("--restart-backoff", type=float, default=1.0, help="first restart delay, s (doubles)")
    sup.add_argument("--max-restarts", type=int, default=5,
                     help="give up (stop everything, exit 1) after this many failed starts in a row")
    sup.add_argument("--ready-timeout", type=float, default=120.0, help="seconds each service may take to be healthy")
    sup.add_argument("--hang-restart-s", type=float, default=20.0,
                     help="restart a child that has not answered its health probe for this long "
                          "(hung, SIGSTOPped; default 20, 0 = never)")
    for svc in ("sim", "brain", "cerebellum", "gateway"):
        p.add_argument(f"--{svc}-arg", action="append", default=[], metavar="ARG",
                       help=f"extra flag for cerebra-{svc} (repeatable)")


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def task_state_path() -> str:
    """This `up`'s cerebellum task state file (removed when the stack stops)."""
    return os.path.join(tempfile.gettempdir(), f"cerebra-up-{os.getpid()}-tasks.json")


def build_children(args: argparse.Namespace) -> list[Child]:
    """The four services with their argv, ports and health checks (ports resolved, 0 -> free).
    Sets args.backend and args.robot (its CliEmbodiment) from the scenario; UpConfigError for a backend that cannot drive it."""
    choice = choose(args.scenario, args.backend, os.environ)
    args.backend, args.robot = choice.backend, choice.robot
    port = {k: (getattr(args, k) or free_port()) for k in
            ("sim_port", "sim_metrics_port", "brain_port", "cerebellum_port", "cerebellum_metrics_port",
             "gateway_port")}
    lo = "127.0.0.1"
    sim_addr, cereb_addr = f"{lo}:{port['sim_port']}", f"{lo}:{port['cerebellum_port']}"
    brain_url = f"http://{lo}:{port['brain_port']}"
    gw_host = args.gateway_host
    gw_shown = lo if gw_host in ("0.0.0.0", "::") else gw_host
    gw_url = f"http://{gw_shown}:{port['gateway_port']}"
    timeout = args.ready_timeout

    sim_argv = [console_script("cerebra-sim"), "--host", lo, "--grpc-port", str(port["sim_port"]),
                "--metrics-port", str(port["sim_metrics_port"]), "--clock", args.sim_clock]
    if args.scenario:
        sim_argv += ["--scenario", args.scenario]
    if args.seed is not None:
        sim_argv += ["--seed", str(args.seed)]
    children = [Child(
        ServiceProcess("sim", sim_argv + args.sim_arg, ready=lambda: grpc_ok(sim_addr)),
        {"grpc": port["sim_port"], "metrics": port["sim_metrics_port"]},
        {"grpc": sim_addr, "metrics": f"http://{lo}:{port['sim_metrics_port']}/metrics"}, timeout,
        live=lambda: grpc_answers(sim_addr))]
    use_brain = args.backend != "none"
    if use_brain:
        brain_argv = [console_script("cerebra-brain"), "--host", lo, "--port", str(port["brain_port"]),
                      "--backend", args.backend]
        children.append(Child(
            ServiceProcess("brain", brain_argv + args.brain_arg, env=choice.brain_env,
                           ready=lambda: brain_ready(f"{brain_url}/health")),
            {"http": port["brain_port"]},
            {"http": brain_url, "health": f"{brain_url}/health", "metrics": f"{brain_url}/metrics"}, timeout,
            live=lambda: http_answers(f"{brain_url}/health")))
    cereb_argv = [console_script("cerebra-cerebellum"), "--host", lo, "--grpc-port", str(port["cerebellum_port"]),
                  "--metrics-port", str(port["cerebellum_metrics_port"]), "--sim-addr", sim_addr,
                  "--brain-url", brain_url if use_brain else ""]
    if args.brain_hz is not None:
        cereb_argv += ["--brain-hz", str(args.brain_hz)]
    if args.sim_clock == "lockstep":
        cereb_argv += ["--lockstep"]
    # The cerebellum's tasks survive its restarts here (a task it ran ends interrupted, never silently lost).
    cereb_argv += ["--task-state-file", task_state_path()]
    children.append(Child(
        ServiceProcess("cerebellum", cereb_argv + args.cerebellum_arg, ready=lambda: grpc_ok(cereb_addr)),
        {"grpc": port["cerebellum_port"], "metrics": port["cerebellum_metrics_port"]},
        {"grpc": cereb_addr, "metrics": f"http://{lo}:{port['cerebellum_metrics_port']}/metrics"}, timeout,
        live=lambda: grpc_answers(cereb_addr)))
    gw_argv = [console_script("cerebra-gateway"), "--host", gw_host, "--port", str(port["gateway_port"]),
               "--cerebellum-addr", cereb_addr, "--sim-addr", sim_addr]
    gw_env = {"GATEWAY_ROBOTS": "", "GATEWAY_DEFAULT_ROBOT": ""}  # one local robot, whatever the env says
    if args.gateway_token is not None:
        gw_env["GATEWAY_TOKEN"] = args.gateway_token
    children.append(Child(
        ServiceProcess("gateway", gw_argv + args.gateway_arg, env=gw_env,
                       ready=lambda: http_ok(f"http://{lo}:{port['gateway_port']}/health")),
        {"http": port["gateway_port"]},
        {"page": f"{gw_url}/", "api": gw_url, "docs": f"{gw_url}/docs", "metrics": f"{gw_url}/metrics"}, timeout,
        live=lambda: http_answers(f"http://{lo}:{port['gateway_port']}/health")))
    return children


def _schedule_restart(c: Child, why: str, args: argparse.Namespace, now: float) -> bool:
    """Plan the restart of a child that died or hung; False when the stack should give up."""
    if args.no_restart:
        say(f"{c.svc.name} {why}; --no-restart: stopping the stack")
        return False
    c.failures_in_row += 1
    if c.failures_in_row > args.max_restarts:
        say(f"{c.svc.name} {why} after {args.max_restarts} restarts in a row; giving up")
        return False
    delay = min(args.restart_backoff * 2 ** (c.failures_in_row - 1), MAX_BACKOFF_S)
    say(f"{c.svc.name} {why}; restarting in {delay:g} s (attempt {c.failures_in_row}/{args.max_restarts})")
    c.restart_at = now + delay
    return True


def _hung(c: Child, args: argparse.Namespace, now: float) -> bool:
    """Probe a running child (once a PROBE_PERIOD_S); True once it has not answered for --hang-restart-s."""
    if args.hang_restart_s <= 0 or now < c.next_probe:
        return False
    c.next_probe = now + PROBE_PERIOD_S
    if c.live():
        c.unresponsive_since = None
        return False
    c.unresponsive_since = c.unresponsive_since or now
    return now - c.unresponsive_since >= args.hang_restart_s


def _restart(c: Child, children: list[Child], args: argparse.Namespace) -> None:
    c.restart_at = None
    c.restarts += 1
    c.started_at = time.monotonic()
    c.unresponsive_since = None
    c.svc.start()
    try:
        c.svc.wait_ready(c.ready_timeout_s)
    except (RuntimeError, TimeoutError) as err:
        say(f"{c.svc.name} restart failed: {err}")
        c.svc.stop(timeout_s=5)
        return
    say(f"{c.svc.name} restarted (pid {c.svc.proc.pid if c.svc.proc else '?'}, restart {c.restarts})")
    write_state(args.state_file, children, args)


def _supervise(children: list[Child], args: argparse.Namespace, stopping: threading.Event) -> int:
    """Restart children that die or hang, with backoff; return an exit code when giving up."""
    while not stopping.wait(0.2):
        now = time.monotonic()
        for c in children:
            if c.svc.alive() and c.restart_at is None:
                if c.failures_in_row and now - c.started_at > STABLE_S:
                    c.failures_in_row = 0
                if not _hung(c, args, now):
                    continue
                say(f"{c.svc.name} (pid {c.svc.proc.pid if c.svc.proc else '?'}) has not answered its health "
                     f"probe for {args.hang_restart_s:g} s; stopping it")
                c.svc.stop(timeout_s=5)
                if not _schedule_restart(c, "hung", args, now):
                    return 1
                write_state(args.state_file, children, args)
            elif c.restart_at is None:
                code = c.svc.proc.returncode if c.svc.proc else None
                if not _schedule_restart(c, f"exited (code {code})", args, now):
                    return 1
                write_state(args.state_file, children, args)
            elif now >= c.restart_at:
                _restart(c, children, args)
    return 0


def run(args: argparse.Namespace) -> int:
    try:
        children = build_children(args)
    except UpConfigError as err:
        print(f"cerebra up: {err}", file=sys.stderr)
        return 2
    busy = [(c.svc.name, kind, p) for c in children for kind, p in c.ports.items() if not _port_free(p)]
    if busy:
        for name, kind, p in busy:
            print(f"cerebra up: port {p} ({name} {kind}) is already in use; pass another one "
                  f"(e.g. --{name}-port, 0 = free port) or stop what uses it", file=sys.stderr)
        return 2

    stopping = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        if stopping.is_set():
            say("already stopping; please wait")
            return
        stopping.set()
        raise Shutdown(signal.Signals(signum).name)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    group = ProcessGroup(log=sys.stdout)
    code = 0
    cereb = next(c for c in children if c.svc.name == "cerebellum")
    try:
        try:
            for c in children:
                say(f"starting {c.svc.name}: {shlex.join(c.svc.argv)}")
                c.started_at = time.monotonic()
                group.add(c.svc, wait_s=c.ready_timeout_s)
                say(f"{c.svc.name} healthy (pid {c.svc.proc.pid if c.svc.proc else '?'})")
            write_state(args.state_file, children, args)
            gw = children[-1].urls
            say(f"ready. page {gw['page']}   API docs {gw['docs']}")
            task = args.robot.task
            say(f"try: cerebra send \"{task}\" --url {gw['api']}   (Ctrl-C stops the robot, then everything)")
            code = _supervise(children, args, stopping)
        except (RuntimeError, TimeoutError) as err:
            say(f"start-up failed: {err}")
            code = 1
        except Shutdown as sig:
            say(f"{sig}: stopping")
    except Shutdown:
        pass
    finally:
        stopping.set()
        try:
            if cereb.svc.alive():
                say("stopping the robot")
                if stop_robot(cereb.urls["grpc"]):
                    say("robot stopped (instruction cleared)")
            say("stopping " + ", ".join(s.name for s in reversed(group.services)))
            group.stop()
        except Shutdown:
            group.stop()
        for s, h in old.items():
            signal.signal(s, h)
        for path in (args.state_file, task_state_path()):
            if path:
                try:
                    os.unlink(path)
                except FileNotFoundError:
                    pass
        say("stopped")
    return code
