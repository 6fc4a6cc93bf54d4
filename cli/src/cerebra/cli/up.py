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
from collections.abc import Callable

from cerebra.cli.procs import (
    ProcessGroup,
    ServiceProcess,
    brain_ready,
    console_script,
    grpc_ok,
    http_ok,
)
from cerebra.cli.up_robot import UpConfigError, choose, scenario_help
from cerebra.cli.up_state import Child, say, stop_robot, write_state
from cerebra.cli.up_supervise import launch_child, supervise
from cerebra.common import brains
from cerebra.common.procs import (
    BRAIN_ANNOUNCE,
    CEREBELLUM_ANNOUNCE,
    GATEWAY_ANNOUNCE,
    SIM_ANNOUNCE,
    grpc_answers,
    http_answers,
)

__all__ = ["Child", "add_parser", "build_children", "run", "stop_robot", "write_state"]
BACKENDS = (*brains.BACKENDS, brains.NO_BRAIN)


class Shutdown(BaseException):
    """Raised from the signal handler so a blocking start-up wait ends at once."""


def add_parser(p: argparse.ArgumentParser, name: str) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = ("Ports: 0 = the service binds a free one and says which (read back, written to --state-file). Services also read their own env settings (SIM_*, BRAIN_*, VLA_*,\n"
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


PORT_KEYS = ("sim_port", "sim_metrics_port", "brain_port", "cerebellum_port", "cerebellum_metrics_port",
             "gateway_port")


def build_children(args: argparse.Namespace) -> list[Child]:
    """The four services with their health checks, in start order. A port given as 0 is bound by the service
    itself and read back from its announce line (Child.learn_ports), so each argv is built just before its
    start from the ports known then. Sets args.backend and args.robot (its CliEmbodiment) from the scenario; UpConfigError for a
    backend that cannot drive it."""
    choice = choose(args.scenario, args.backend, os.environ)
    args.backend, args.robot = choice.backend, choice.robot
    port = {k: int(getattr(args, k) or 0) for k in PORT_KEYS}
    lo = "127.0.0.1"
    gw_host = args.gateway_host
    gw_shown = lo if gw_host in ("0.0.0.0", "::") else gw_host
    timeout = args.ready_timeout
    use_brain = args.backend != "none"

    def sim_addr() -> str:
        return f"{lo}:{port['sim_port']}"

    def cereb_addr() -> str:
        return f"{lo}:{port['cerebellum_port']}"

    def brain_url() -> str:
        return f"http://{lo}:{port['brain_port']}"

    def gw_url() -> str:
        return f"http://{gw_shown}:{port['gateway_port']}"

    def child(svc: ServiceProcess, port_keys: dict[str, str], argv_for: Callable[[], list[str]],
              urls_for: Callable[[], dict[str, str]], live: Callable[[], bool]) -> Child:
        c = Child(svc, {}, {}, timeout, live=live, port_keys=port_keys, bound=port, argv_for=argv_for,
                  urls_for=urls_for)
        c.prepare()
        c.learn_ports()
        return c

    def sim_argv() -> list[str]:
        argv = [console_script("cerebra-sim"), "--host", lo, "--grpc-port", str(port["sim_port"]),
                "--metrics-port", str(port["sim_metrics_port"]), "--clock", args.sim_clock]
        if args.scenario:
            argv += ["--scenario", args.scenario]
        if args.seed is not None:
            argv += ["--seed", str(args.seed)]
        return argv + args.sim_arg

    children = [child(
        ServiceProcess("sim", [], ready=lambda: grpc_ok(sim_addr()), announce=SIM_ANNOUNCE),
        {"grpc": "sim_port", "metrics": "sim_metrics_port"}, sim_argv,
        lambda: {"grpc": sim_addr(), "metrics": f"http://{lo}:{port['sim_metrics_port']}/metrics"},
        live=lambda: grpc_answers(sim_addr()))]
    if use_brain:
        children.append(child(
            ServiceProcess("brain", [], env=choice.brain_env, ready=lambda: brain_ready(f"{brain_url()}/health"),
                           announce=BRAIN_ANNOUNCE),
            {"http": "brain_port"},
            lambda: [console_script("cerebra-brain"), "--host", lo, "--port", str(port["brain_port"]),
                     "--backend", args.backend, *args.brain_arg],
            lambda: {"http": brain_url(), "health": f"{brain_url()}/health", "metrics": f"{brain_url()}/metrics"},
            live=lambda: http_answers(f"{brain_url()}/health")))

    def cereb_argv() -> list[str]:
        argv = [console_script("cerebra-cerebellum"), "--host", lo, "--grpc-port", str(port["cerebellum_port"]),
                "--metrics-port", str(port["cerebellum_metrics_port"]), "--sim-addr", sim_addr(),
                "--brain-url", brain_url() if use_brain else ""]
        if args.brain_hz is not None:
            argv += ["--brain-hz", str(args.brain_hz)]
        if args.sim_clock == "lockstep":
            argv += ["--lockstep"]
        # The cerebellum's tasks survive its restarts here (a task it ran ends interrupted, never silently lost).
        return argv + ["--task-state-file", task_state_path(), *args.cerebellum_arg]

    children.append(child(
        ServiceProcess("cerebellum", [], ready=lambda: grpc_ok(cereb_addr()), announce=CEREBELLUM_ANNOUNCE),
        {"grpc": "cerebellum_port", "metrics": "cerebellum_metrics_port"}, cereb_argv,
        lambda: {"grpc": cereb_addr(), "metrics": f"http://{lo}:{port['cerebellum_metrics_port']}/metrics"},
        live=lambda: grpc_answers(cereb_addr())))
    gw_env = {"GATEWAY_ROBOTS": "", "GATEWAY_DEFAULT_ROBOT": ""}  # one local robot, whatever the env says
    if args.gateway_token is not None:
        gw_env["GATEWAY_TOKEN"] = args.gateway_token
    children.append(child(
        ServiceProcess("gateway", [], env=gw_env, ready=lambda: http_ok(f"http://{lo}:{port['gateway_port']}/health"),
                       announce=GATEWAY_ANNOUNCE),
        {"http": "gateway_port"},
        lambda: [console_script("cerebra-gateway"), "--host", gw_host, "--port", str(port["gateway_port"]),
                 "--cerebellum-addr", cereb_addr(), "--sim-addr", sim_addr(), *args.gateway_arg],
        lambda: {"page": f"{gw_url()}/", "api": gw_url(), "docs": f"{gw_url()}/docs", "metrics": f"{gw_url()}/metrics"},
        live=lambda: http_answers(f"http://{lo}:{port['gateway_port']}/health")))
    return children


def run(args: argparse.Namespace) -> int:
    try:
        children = build_children(args)
    except UpConfigError as err:
        print(f"cerebra up: {err}", file=sys.stderr)
        return 2
    busy = [(c.svc.name, kind, p) for c in children for kind, p in c.ports.items() if p and not _port_free(p)]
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
                c.prepare()   # the ports of the services started before it are known now
                say(f"starting {c.svc.name}: {shlex.join(c.svc.argv)}")
                c.started_at = time.monotonic()
                group.attach(c.svc)
                launch_child(c)
                group.add(c.svc, wait_s=c.ready_timeout_s)
                say(f"{c.svc.name} healthy (pid {c.svc.proc.pid if c.svc.proc else '?'}, ports {c.ports})")
            write_state(args.state_file, children, args)
            gw = children[-1].urls
            say(f"ready. page {gw['page']}   API docs {gw['docs']}")
            task = args.robot.task
            say(f"try: cerebra send \"{task}\" --url {gw['api']}   (Ctrl-C stops the robot, then everything)")
            code = supervise(children, args, stopping)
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
