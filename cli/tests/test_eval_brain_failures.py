"""`cerebra eval` counts every brain request by outcome and says so when the brain mostly failed.

The brain here is what a client sees behind a proxy whose brain is down: every request answered
502 Bad Gateway (a loopback HTTP server), with the real lockstep sim and cerebellum."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from cerebra.cli import evalmetrics as em
from cerebra.cli.evalreport import table
from cerebra.cli.evalrun import new_outcomes
from cerebra.cli.procs import ProcessGroup, cerebellum_process, sim_process


class BadGateway(BaseHTTPRequestHandler):
    def _answer(self) -> None:
        length = int(self.headers.get("content-length") or 0)
        if length:
            self.rfile.read(length)
        body = b"<html><body><h1>502 Bad Gateway</h1></body></html>"
        self.send_response(502)
        self.send_header("content-type", "text/html")
        self.send_header("content-length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:
        self._answer()

    def do_POST(self) -> None:
        self._answer()

    def log_message(self, *_args: object) -> None:
        return None


@pytest.fixture()
def bad_gateway() -> Iterator[str]:
    server = ThreadingHTTPServer(("127.0.0.1", 0), BadGateway)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def test_new_outcomes_counts_only_what_grew() -> None:
    assert new_outcomes(None, {"ok": 3}) == {}
    assert new_outcomes({"ok": 3}, {"ok": 4, "http_502": 1}) == {"ok": 1, "http_502": 1}
    assert new_outcomes({"ok": 9}, {"ok": 1}) == {}  # a restarted cerebellum counts from 0 again


def test_brain_counts_stop_at_the_end_of_the_episode() -> None:
    outcomes = [(0.0, {"ok": 1}), (0.5, {"http_502": 1}), (1.0, {"timeout": 1}), (2.0, {"ok": 1})]
    assert em.brain_counts(outcomes, 1.5) == (3, {"http_502": 1, "timeout": 1})


def test_the_table_says_so_only_when_most_answers_failed() -> None:
    base: dict[str, object] = {"decision_share": {}, "mean_time_to_goal_s": None, "success_rate": 0.0, "spl": 0.0, "collisions": 0,
            "collisions_robot_caused": 0, "brain_latency_ms_p50": None, "brain_latency_ms_p95": None}
    bad = table([], {**base, "brain_requests": 10, "brain_failures": {"http_502": 6}})
    assert bad.splitlines()[0].startswith("THE BRAIN FAILED: 6 of its 10 answers")
    assert "brain requests: 10, 6 failed (http_502 6)" in bad
    fine = table([], {**base, "brain_requests": 10, "brain_failures": {"timeout": 5}})
    assert "THE BRAIN FAILED" not in fine and "brain requests: 10, 5 failed (timeout 5)" in fine


@pytest.mark.slow
def test_eval_with_a_brain_that_always_answers_502(bad_gateway: str) -> None:
    with ProcessGroup() as group:
        sim, sim_addr, _ = sim_process(clock="lockstep")
        group.add(sim, wait_s=180)
        cb, cb_addr, _ = cerebellum_process(sim_addr=sim_addr, brain_url=bad_gateway, brain_hz=2.0, lockstep=True)
        group.add(cb, wait_s=120)
        proc = subprocess.run(
            [sys.executable, "-m", "cerebra.cli.main", "eval", "--stack", f"sim={sim_addr},cerebellum={cb_addr}",
             "--scenario", "stage1", "--episodes", "1", "--seed", "0", "--time-limit", "8", "--quiet"],
            capture_output=True, text=True, timeout=300, env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    summary = json.loads(lines[-1])
    assert summary["brain_requests"] > 5, summary  # 2 Hz for 8 sim seconds
    assert summary["brain_failures"] == {"http_502": summary["brain_requests"]}
    assert summary["brain_calls"] == 0
    assert lines[0].startswith(f"THE BRAIN FAILED: {summary['brain_requests']} of its "
                               f"{summary['brain_requests']} answers"), proc.stdout[:2000]
