"""Several server processes on one port (BRAIN_WORKERS): all serve, metrics add up, stop together."""

from __future__ import annotations

import concurrent.futures
import os
import re
import signal
import subprocess
import time

import httpx
import pytest
from brain_testutil import BRAIN, jpeg_b64, scene

from cerebra.brain.server import available_cpus


def _requests_200(text: str) -> float:
    m = re.search(r'^cerebra_brain_requests_total\{backend="rule",status="200"\} ([0-9.e+]+)$', text, re.M)
    return float(m.group(1)) if m else 0.0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _serve_until_both_answer(brain, requests: int) -> tuple[list[int], set[int]]:
    """/act over fresh connections (8 at a time) until `requests` were sent and both workers answered:
    (status codes, worker pids seen). The kernel picks which worker accepts a connection."""
    body = {"instruction": "go to the white cylinder", "image_b64": jpeg_b64(scene())}

    def one_request(_: int) -> tuple[int, int]:
        with httpx.Client(base_url=brain.url, timeout=30) as c:
            return c.post("/act", json=body).status_code, c.get("/health").json()["pid"]

    codes: list[int] = []
    pids: set[int] = set()
    deadline = time.monotonic() + 60
    while (len(codes) < requests or len(pids) < 2) and time.monotonic() < deadline:
        with concurrent.futures.ThreadPoolExecutor(8) as pool:
            for code, pid in pool.map(one_request, range(16)):
                codes.append(code)
                pids.add(pid)
    return codes, pids


def test_two_workers_share_the_port_and_metrics_add_up(brain_factory):
    brain = brain_factory("--backend", "rule", "--workers", "2")
    codes, pids = _serve_until_both_answer(brain, 80)
    assert codes and all(code == 200 for code in codes)
    assert len(pids) == 2 and brain.proc.pid not in pids
    health = brain.client.get("/health").json()
    assert health["workers"] == 2 and health["ready"]
    # Whichever process answers /metrics reports both processes' requests.
    text = brain.client.get("/metrics").text
    assert _requests_200(text) == len(codes)
    assert 'cerebra_brain_ready{backend="rule"} 1.0' in text

    # SIGTERM to the parent stops every worker; the parent exits 0.
    brain.proc.send_signal(signal.SIGTERM)
    assert brain.proc.wait(20) == 0
    assert not any(_alive(pid) for pid in pids)


def test_workers_do_not_outlive_a_killed_supervisor(brain_factory):
    brain = brain_factory("--backend", "rule", "--workers", "2")
    _, pids = _serve_until_both_answer(brain, 1)
    assert len(pids) == 2
    brain.proc.kill()
    brain.proc.wait(10)
    deadline = time.monotonic() + 20
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids)
    with pytest.raises(httpx.TransportError):
        httpx.get(brain.url + "/health", timeout=2)


def test_single_process_brain_exits_0_on_sigterm(brain_factory):
    brain = brain_factory("--backend", "rule", "--workers", "1")
    assert brain.client.get("/health").json()["pid"] == brain.proc.pid
    brain.proc.send_signal(signal.SIGTERM)
    assert brain.proc.wait(20) == 0


def test_model_backends_refuse_several_workers():
    proc = subprocess.run([BRAIN, "--host", "127.0.0.1", "--port", "0", "--backend", "ollama", "--workers", "2"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "BRAIN_WORKERS" in proc.stderr and "ollama" in proc.stderr


@pytest.mark.parametrize("backend", ["rule", "adversarial"])
def test_auto_workers_one_per_cpu_only_for_the_stateless_rule_backend(brain_factory, backend):
    brain = brain_factory("--backend", backend)
    want = available_cpus() if backend == "rule" else 1
    assert brain.client.get("/health").json()["workers"] == want


def test_cpu_count_honours_a_container_cpu_quota(tmp_path):
    cpus = len(os.sched_getaffinity(0))
    quota = tmp_path / "cpu.max"
    quota.write_text("max 100000\n")
    assert available_cpus(str(quota)) == cpus
    quota.write_text("150000 100000\n")   # limits.cpu: 1.5
    assert available_cpus(str(quota)) == min(cpus, 2)
    quota.write_text("50000 100000\n")
    assert available_cpus(str(quota)) == 1
    assert available_cpus(str(tmp_path / "missing")) == cpus
