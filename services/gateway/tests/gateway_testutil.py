"""Helpers for the gateway tests: real sim + cerebellum processes, SSE parsing, waiting."""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx

from cerebra.cli.procs import cerebellum_process, sim_process
from cerebra.common.procs import ServiceProcess

os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass
class Robot:
    sim_addr: str
    cerebellum_addr: str
    cerebellum: ServiceProcess
    sim: ServiceProcess


def start_robot(log_name: str = "") -> Robot:
    """A realtime sim (stage1) and a cerebellum with no brain (fallback only): a real robot, no fakes."""
    log = sys.stderr if os.environ.get("GATEWAY_TEST_LOGS") else None
    sim, sim_addr, _ = sim_process(f"sim{log_name}", clock="realtime", scenario="stage1", seed=0)
    sim.log = log
    sim.start().wait_ready(60)
    cb, cb_addr, _ = cerebellum_process(f"cerebellum{log_name}", sim_addr=sim_addr, brain_url="", brain_hz=0.2,
                                        lockstep=False)
    cb.log = log
    try:
        cb.start().wait_ready(60)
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


def alertmanager_note(*alerts: tuple[str, str, str, str]) -> dict[str, Any]:
    """An Alertmanager webhook body (version 4) as Alertmanager posts it; each alert is
    (alertname, severity, status, summary), its fingerprint derived from the name."""
    items: list[dict[str, Any]] = [{"status": status, "labels": {"alertname": name, "severity": severity, "job": "cerebra-cerebellum",
                                           "instance": "cerebellum:9102"},
              "annotations": {"summary": summary, "description": f"{summary} (details)"},
              "startsAt": "2026-12-15T13:08:45.828Z",
              "endsAt": "0001-01-01T00:00:00Z" if status == "firing" else "2026-12-15T13:20:45.828Z",
              "generatorURL": "http://prometheus:9090/graph?g0.expr=up+%3D%3D+0&g0.tab=1",
              "fingerprint": hashlib.sha256(name.encode()).hexdigest()[:16]} for name, severity, status, summary in alerts]
    status = "firing" if any(a["status"] == "firing" for a in items) else "resolved"
    return {"receiver": "gateway", "status": status, "alerts": items,
            "groupLabels": {"alertname": items[0]["labels"]["alertname"]},
            "commonLabels": {"job": "cerebra-cerebellum"}, "commonAnnotations": {},
            "externalURL": "http://alertmanager:9093", "version": "4",
            "groupKey": "{}:{alertname=" + json.dumps(items[0]["labels"]["alertname"]) + "}", "truncatedAlerts": 0}
