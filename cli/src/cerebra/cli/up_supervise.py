"""`cerebra up`'s supervision of its children: start one and learn its ports, and restart the ones that die
or hang, with backoff, until one fails too often."""

from __future__ import annotations

import argparse
import threading
import time

from cerebra.cli.up_state import Child, say, write_state

STABLE_S = 60.0
MAX_BACKOFF_S = 30.0
PROBE_PERIOD_S = 1.0  # liveness probe of each running child


def launch_child(c: Child) -> None:
    """Start a prepared child and learn the ports it bound (its health checks and dependents need them);
    stopped again if it exits or never says where it listens."""
    c.svc.start()
    try:
        c.svc.wait_ports(c.ready_timeout_s)
    except BaseException:
        c.svc.stop(timeout_s=5)
        raise
    c.learn_ports()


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
    c.prepare()
    try:
        launch_child(c)
        c.svc.wait_ready(c.ready_timeout_s)
    except (RuntimeError, TimeoutError) as err:
        say(f"{c.svc.name} restart failed: {err}")
        c.svc.stop(timeout_s=5)
        return
    say(f"{c.svc.name} restarted (pid {c.svc.proc.pid if c.svc.proc else '?'}, restart {c.restarts})")
    write_state(args.state_file, children, args)


def supervise(children: list[Child], args: argparse.Namespace, stopping: threading.Event) -> int:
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
