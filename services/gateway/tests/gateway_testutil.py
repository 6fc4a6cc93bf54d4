"""Helpers for the gateway tests: real sim + cerebellum processes, SSE parsing, waiting."""

from __future__ import annotations

import hashlib
import json
import os
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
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
    sim_metrics: str = ""   # the sim's metrics base URL


def start_robot(log_name: str = "", brain_url: str = "", scenario: str = "stage1") -> Robot:
    """A realtime sim (stage1; `lift` etc. for the arm) and a cerebellum (with no brain: fallback only):
    a real robot, no fakes."""
    log = sys.stderr if os.environ.get("GATEWAY_TEST_LOGS") else None
    sim, sim_addr, sim_metrics = sim_process(f"sim{log_name}", clock="realtime", scenario=scenario, seed=0)
    sim.log = log
    sim.start().wait_ready(120)
    cb, cb_addr, _ = cerebellum_process(f"cerebellum{log_name}", sim_addr=sim_addr, brain_url=brain_url,
                                        brain_hz=2.0 if brain_url else 0.2, lockstep=False)
    cb.log = log
    try:
        cb.start().wait_ready(60)
    except Exception:
        sim.stop()
        raise
    return Robot(sim_addr, cb_addr, cb, sim, sim_metrics)


# The path the thinking robot's brain reports (conftest.thinking_robot): an L to the target, odometry frame.
BRAIN_PATH = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0]]


@dataclass
class StandinBrain:
    """A brain over loopback that speaks the brain's HTTP API (docs/CONTRACTS.md "Brain HTTP API") and answers
    every `/act` with a slow forward action and the `debug` object it holds, as a mapping brain would.
    (The real mapping brain is a separate backend; the gateway only passes its debug object on.)"""

    debug: dict[str, Any]
    requests: int = 0
    server: ThreadingHTTPServer = field(init=False)

    def __post_init__(self) -> None:
        brain = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *_: Any) -> None:
                pass

            def _json(self, body: dict[str, Any]) -> None:
                payload = json.dumps(body).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)

            def do_GET(self) -> None:  # /health
                self._json({"ok": True, "ready": True, "backend": "standin"})

            def do_POST(self) -> None:  # /act, /reset
                self.rfile.read(int(self.headers.get("Content-Length", 0)))
                if self.path != "/act":
                    self._json({"ok": True})
                    return
                brain.requests += 1
                self._json({"action": {"linear_x": 0.05, "angular_z": 0.0}, "model": "standin-map", "raw": "",
                            "latency_ms": 1.0, "debug": brain.debug})

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.server_address[1]}"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def map_debug(path: list[list[float]], target: list[float], pose: list[float]) -> dict[str, Any]:
    """A mapping brain's debug object: a 10 x 10 m map (0.05 m cells, origin (-5, -5)) explored only in
    x, y in [-2, 2] (free inside an occupied border, bar an unknown quadrant x > 1, y > 0), `path`, `target`
    and `pose` (docs/CONTRACTS.md)."""
    import base64
    import io

    import numpy as np
    from PIL import Image

    cells = np.full((200, 200), 128, dtype=np.uint8)
    cells[60:140, 60:140] = 0
    cells[61:139, 61:139] = 255
    cells[100:139, 120:139] = 128  # rows from 100 (y > 0), columns from 120 (x > 1): unknown
    buf = io.BytesIO()
    Image.fromarray(cells, mode="L").save(buf, format="PNG")
    return {"map": {"origin_x": -5.0, "origin_y": -5.0, "resolution": 0.05, "width": 200, "height": 200,
                    "png_b64": base64.b64encode(buf.getvalue()).decode()},
            "path": path, "target": target, "pose": pose, "mode": "explore"}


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


ALERTS_TOKEN = "alerts-test-credential"   # the alert webhook's credential of the tests' open gateways
ALERTS_AUTH = {"Authorization": f"Bearer {ALERTS_TOKEN}"}
