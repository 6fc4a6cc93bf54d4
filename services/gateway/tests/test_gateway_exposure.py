"""Safe defaults when published: a gateway reachable beyond loopback starts only with a token (or an
explicit, warned opt-out), and the alert webhook always needs a credential of its own."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import pytest
from gateway_testutil import Gateway, Robot, alertmanager_note

from cerebra.common.net import free_port
from cerebra.common.procs import console_script
from cerebra.gateway.exposure import alerts_credential, beyond_loopback, published_host, start_problem


@pytest.mark.parametrize("mapping,host", [("127.0.0.1:8080:8080", "127.0.0.1"), ("127.0.0.1::8080", "127.0.0.1"),
                                          ("8080:8080", ""), ("0.0.0.0:8080:8080", "0.0.0.0"), ("8080", ""),
                                          ("[::1]:8080:8080", "::1"), ("10.0.0.5:80:8080/tcp", "10.0.0.5")])
def test_published_host_of_a_compose_port_mapping(mapping, host):
    assert published_host(mapping) == host


def test_what_counts_as_beyond_loopback():
    assert not beyond_loopback("127.0.0.1") and not beyond_loopback("localhost") and not beyond_loopback("::1")
    assert beyond_loopback("0.0.0.0") and beyond_loopback("::") and beyond_loopback("192.168.1.4")
    assert not beyond_loopback("0.0.0.0", "127.0.0.1:8080:8080")       # in a container, published on loopback
    assert beyond_loopback("0.0.0.0", "8080:8080")
    assert start_problem("0.0.0.0", "", "tok", False) == ("", "")
    assert start_problem("0.0.0.0", "", "", False)[0] == "error"
    assert start_problem("0.0.0.0", "", "", True)[0] == "warning"


def test_the_webhook_credential_file_is_created_random_and_kept(tmp_path: Path):
    f = tmp_path / "alerts" / "token"
    first = alerts_credential("", str(f), "writetoken")
    assert len(first) == 48 and f.read_text() == first
    assert alerts_credential("", str(f), "writetoken") == first
    assert alerts_credential("own", str(f), "writetoken") == "own"
    assert alerts_credential("", "", "writetoken") == "writetoken" and alerts_credential("", "", "") == ""


def run_gateway(robot: Robot, **env: str) -> tuple[int | None, str]:
    """Start cerebra-gateway with GATEWAY_* `env`; (exit code or None when it served, its log)."""
    port = free_port()
    full = {**os.environ, "GATEWAY_PORT": str(port), "GATEWAY_CEREBELLUM_ADDR": robot.cerebellum_addr,
            "GATEWAY_SIM_ADDR": robot.sim_addr, **{f"GATEWAY_{k.upper()}": v for k, v in env.items()}}
    proc = subprocess.Popen([console_script("cerebra-gateway")], env=full, stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code in (200, 503):
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        code = proc.poll()
    finally:
        if proc.poll() is None:
            proc.terminate()
        _, err = proc.communicate(timeout=20)
    return code, err


def test_a_gateway_on_every_interface_without_a_token_does_not_start(robot: Robot):
    code, log = run_gateway(robot, host="0.0.0.0")
    assert code == 2 and "without a token" in log and "GATEWAY_TOKEN" in log, log[-2000:]
    code, log = run_gateway(robot, host="0.0.0.0", published="8080:8080")
    assert code == 2, log[-2000:]


def test_a_gateway_published_on_loopback_or_with_a_token_or_opted_out_starts(robot: Robot):
    assert run_gateway(robot, host="0.0.0.0", published="127.0.0.1::8080")[0] is None
    assert run_gateway(robot, host="0.0.0.0", token="t0ken")[0] is None
    code, log = run_gateway(robot, host="0.0.0.0", allow_no_token="true")
    assert code is None and "WARNING" in log and "WITHOUT a token" in log, log[-2000:]


def test_the_webhook_needs_its_own_credential_even_without_a_token(robot: Robot,
                                                                     start_gateway: Callable[..., Gateway]):
    note = alertmanager_note(("Fake", "critical", "firing", "fake alert"))
    open_gw = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr)
    r = httpx.post(f"{open_gw.url}/alerts/webhook", json=note, timeout=10)
    assert r.status_code == 401 and "GATEWAY_ALERTS_TOKEN" in r.json()["detail"]
    assert httpx.get(f"{open_gw.url}/alerts", timeout=10).json()["alerts"] == []
    own = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, token="w",
                        alerts_token="a")
    assert httpx.post(f"{own.url}/alerts/webhook", json=note, timeout=10,
                      headers={"Authorization": "Bearer w"}).status_code == 401   # the write token is not it
    assert httpx.post(f"{own.url}/alerts/webhook", json=note, timeout=10,
                      headers={"Authorization": "Bearer a"}).status_code == 200
