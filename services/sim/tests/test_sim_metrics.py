"""The sim's metrics port as Prometheus and container probes meet it: counters from 0, quiet about resets."""

from __future__ import annotations

import socket
import struct
import time
import urllib.request
from typing import Any

import pytest

from cerebra.testsupport.metrics import has, value
from cerebra.v1 import sim_pb2


def scrape(sim: Any) -> str:
    with urllib.request.urlopen(f"http://127.0.0.1:{sim.metrics_port}/metrics", timeout=5) as resp:
        return resp.read().decode()


def reset_connection(port: int, request: bytes = b"") -> None:
    """Connect, optionally send bytes, and close with SO_LINGER 0: the kernel sends RST, not FIN."""
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    if request:
        s.sendall(request)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.close()


@pytest.fixture
def sim(stage2_sim: Any) -> Any:
    return stage2_sim


def test_sim_metrics_labelled_counters_start_at_zero(sim: Any) -> None:
    """Prometheus's increase() misses a counter's first event unless the series was exported at 0 before it."""
    text = scrape(sim)
    for result in ("ok", "clamped", "invalid"):
        assert value(text, "cerebra_sim_twists_total", result=result) == 0.0, result
    for scenario in ("stage1", "stage2", "stage3", "stage4"):
        assert has(text, "cerebra_sim_resets_total", scenario=scenario), scenario
    arena = sim.stub().GetArena(sim_pb2.GetArenaRequest(), timeout=10)
    objects = [s.name for s in [*arena.walls, *arena.obstacles, arena.target]]
    assert len(arena.obstacles) >= 3
    for name in objects:
        assert value(text, "cerebra_sim_collisions_total", object=name) == 0.0, name


def test_sim_metrics_new_arena_objects_are_exported_at_zero_on_reset(sim: Any) -> None:
    arena = sim.stub().Reset(sim_pb2.ResetRequest(scenario="stage2", seed=11), timeout=30).arena
    text = scrape(sim)
    for o in arena.obstacles:
        assert has(text, "cerebra_sim_collisions_total", object=o.name), o.name


def test_sim_metrics_port_logs_nothing_for_a_reset_connection(sim: Any) -> None:
    """Container probes that hang up early reset the connection; that is not an error worth a traceback."""
    before = len(sim.lines)
    for _ in range(3):
        reset_connection(sim.metrics_port)
        reset_connection(sim.metrics_port, b"GET /readyz HTTP/1.0\r\n")  # mid-request
        reset_connection(sim.metrics_port, b"GET /metrics HTTP/1.0\r\n\r\n")  # before reading the answer
    deadline = time.monotonic() + 3.0  # give the handler threads time to fail (they would within ms)
    while time.monotonic() < deadline and not any("Traceback" in ln for ln in sim.lines[before:]):
        time.sleep(0.1)
    assert has(scrape(sim), "cerebra_sim_twists_total", result="ok")  # still serving
    logged = "".join(sim.lines[before:])
    assert "Traceback" not in logged and "ConnectionResetError" not in logged, logged
