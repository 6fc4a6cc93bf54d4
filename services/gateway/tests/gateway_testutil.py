"""Helpers for the gateway tests: real sim + cerebellum processes, SSE parsing, waiting."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx

from cerebra.cli.procs import ServiceProcess, console_script, free_port, grpc_ok

os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass
class Robot:
    sim_addr: str
    cerebellum_addr: str
    cerebellum: ServiceProcess
    sim: ServiceProcess


def start_robot(log_name: str = "") -> Robot:
    """A realtime sim (stage1) and a cerebellum with no brain (fallback only): a real robot, no fakes."""
    sim_port, sim_metrics, cb_port, cb_metrics = (free_port() for _ in range(4))
    sim_addr, cb_addr = f"127.0.0.1:{sim_port}", f"127.0.0.1:{cb_port}"
    log = sys.stderr if os.environ.get("GATEWAY_TEST_LOGS") else None
    sim = ServiceProcess(f"sim{log_name}", [console_script("cerebra-sim"), "--host", "127.0.0.1", "--grpc-port",
                                            str(sim_port), "--metrics-port", str(sim_metrics), "--clock", "realtime",
                                            "--scenario", "stage1", "--seed", "0"],
                         ready=lambda: grpc_ok(sim_addr), log=log).start()
    sim.wait_ready(60)
    cb = ServiceProcess(f"cerebellum{log_name}", [console_script("cerebra-cerebellum"), "--host", "127.0.0.1",
                                                  "--grpc-port", str(cb_port), "--metrics-port", str(cb_metrics),
                                                  "--sim-addr", sim_addr, "--brain-url", ""],
                        ready=lambda: grpc_ok(cb_addr), log=log).start()
    try:
        cb.wait_ready(60)
    except Exception:
        sim.stop()
        raise
    return Robot(sim_addr, cb_addr, cb, sim)


@dataclass
class Gateway:
    url: str
    proc: ServiceProcess




def sse_events(resp: httpx.Response) -> Iterator[tuple[str, Any]]:
    """(event, parsed data) pairs of a Server-Sent Events response."""
    event, data = "", []
    for line in resp.iter_lines():
        if line.startswith("event:"):
            event = line[6:].strip()
        elif line.startswith("data:"):
            data.append(line[5:].strip())
        elif line == "" and data:
            yield event, json.loads("\n".join(data))
            event, data = "", []
