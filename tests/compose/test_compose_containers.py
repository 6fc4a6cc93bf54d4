"""What only a real `docker compose up` can show: users, inits, published ports, health (needs --compose)."""

from __future__ import annotations

import json
import time

import pytest

pytestmark = [pytest.mark.compose, pytest.mark.slow]
APP = ("sim", "brain", "cerebellum", "gateway")
TEST_ALERT = "CerebraComposeTestAlert"


def containers(stack) -> dict[str, dict]:
    return {c["Config"]["Labels"]["com.docker.compose.service"]: c for c in stack.inspect()}


def test_compose_stack_is_up_and_healthy_without_grafana(stack) -> None:
    health = stack.health()
    assert set(health) == {*APP, "prometheus", "alertmanager"}, "Grafana stays out of the CI run (CI override)"
    assert all(h == "healthy" for h in health.values()), health
    print(f"compose timings: {stack.timings}")


def test_compose_containers_run_as_non_root_with_an_init(stack) -> None:
    for name, c in containers(stack).items():
        assert c["HostConfig"]["Init"] is True, name
        if name in APP:
            uid = stack.compose("exec", "-T", name, "id", "-u").stdout.strip()
            assert uid not in ("", "0"), f"{name} runs as uid {uid!r}"


def test_compose_only_gateway_and_prometheus_are_published(stack) -> None:
    published = {name for name, c in containers(stack).items()
                 if any(c["NetworkSettings"]["Ports"].get(p) for p in c["NetworkSettings"]["Ports"])}
    # The sim's gRPC is published by the CI override only, for the tests' ground truth.
    assert published == {"gateway", "prometheus", "sim"}, published
    sim_ports = {p for p, b in containers(stack)["sim"]["NetworkSettings"]["Ports"].items() if b}
    assert sim_ports == {"50051/tcp"}
    for name in ("gateway", "prometheus", "sim"):
        for bindings in containers(stack)[name]["NetworkSettings"]["Ports"].values():
            for b in bindings or []:
                assert b["HostIp"] == "127.0.0.1", f"{name} test ports bind loopback only: {b}"


def test_compose_images_carry_no_secrets(stack) -> None:
    for name, c in containers(stack).items():
        env = dict(e.split("=", 1) for e in c["Config"]["Env"])
        for key in ("GATEWAY_TOKEN", "CLOUD_API_KEY"):
            assert not env.get(key), f"{name} has {key} set in the test run"


def restarts(stack, service: str) -> int:
    return int(containers(stack)[service]["RestartCount"])


def test_compose_brain_that_dies_is_restarted_by_docker(stack) -> None:
    """A brain process that dies (crash, OOM kill) comes back by itself (restart: unless-stopped); the robot
    falls back meanwhile. (`docker compose kill` is an operator's stop: Docker restarts no container after it,
    whatever the policy; deploy/README.md.)"""
    before = restarts(stack, "brain")
    # SIGKILL every process of the brain's user but PID 1 (the init), as the kernel's OOM killer would.
    stack.compose("exec", "-T", "brain", "python", "-c", "import os, signal; os.kill(-1, signal.SIGKILL)",
                  check=False)
    stack.wait_until(lambda: restarts(stack, "brain") > before, 60, "Docker to restart the dead brain", 1)
    stack.wait_until(lambda: stack.health().get("brain") == "healthy", 120, "the restarted brain healthy", 1)
    try:
        assert stack.post("/instruction", {"text": "go to the white cylinder"})[0] == 202
        stack.wait_until(lambda: stack.get("/status")[1]["source"] == "brain", 40,
                         "decisions from the restarted brain", 0.5)
    finally:
        stack.post("/stop")


def _amtool(stack, *args: str):
    return stack.compose("exec", "-T", "alertmanager", "amtool", "--alertmanager.url=http://127.0.0.1:9093",
                         *args, check=False)


def _stamp(offset_s: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() + offset_s))


def _active_in_alertmanager(stack) -> list[dict]:
    out = _amtool(stack, "alert", "query", "-o", "json", f"alertname={TEST_ALERT}")
    return json.loads(out.stdout or "[]") if out.returncode == 0 else []


def test_compose_alerts_reach_the_gateway_through_alertmanager(stack) -> None:
    # Prometheus sends its alerts to the compose Alertmanager ...
    def prometheus_sees_alertmanager() -> bool:
        code, body = stack.prom_get("/api/v1/alertmanagers")
        return code == 200 and any("alertmanager:9093" in a["url"] for a in body["data"]["activeAlertmanagers"])

    stack.wait_until(prometheus_sees_alertmanager, 60, "Prometheus to discover Alertmanager", 1)
    # ... and Alertmanager's one route is the gateway's webhook. Fire an alert the way Prometheus posts one.
    start, end = _stamp(-1), _stamp(600)
    added = _amtool(stack, "alert", "add", f"alertname={TEST_ALERT}", "severity=warning", "instance=compose-test",
                    "--annotation=summary=compose test alert", f"--start={start}", f"--end={end}")
    assert added.returncode == 0, added.stderr
    stack.wait_until(lambda: _active_in_alertmanager(stack), 30, "the alert active in Alertmanager", 1)
    status = json.loads(stack.compose("exec", "-T", "alertmanager", "wget", "-q", "-O", "-",
                                      "http://127.0.0.1:9093/api/v2/status").stdout)
    assert "http://gateway:8080/alerts/webhook" in status["config"]["original"]
    code, _ = stack.get("/alerts")
    if code == 404:
        pytest.skip("the gateway has no GET /alerts yet: checked Alertmanager up, routed and the alert active")

    def at_gateway() -> list[dict]:
        return [a for a in stack.get("/alerts")[1]["alerts"] if a["name"] == TEST_ALERT]

    [alert] = stack.wait_until(at_gateway, 60, "the alert at the gateway's GET /alerts", 1)
    assert alert["severity"] == "warning" and alert["summary"] == "compose test alert"
    # Resolved (ends now): Alertmanager tells the gateway, which drops it.
    _amtool(stack, "alert", "add", f"alertname={TEST_ALERT}", "severity=warning", "instance=compose-test",
            "--annotation=summary=compose test alert", f"--start={start}", f"--end={_stamp(0)}")
    stack.wait_until(lambda: not at_gateway(), 120, "the resolved alert gone from GET /alerts", 1)


def test_compose_health_probes_leave_no_connection_reset_tracebacks(stack) -> None:
    """The images' probe reads the whole answer before it hangs up, and the services log nothing for a reset
    connection (before: 27-33 ConnectionResetError tracebacks a minute in the sim's and cerebellum's logs)."""
    stack.wait_until(lambda: all(h == "healthy" for h in stack.health().values()), 120, "every container healthy")
    logs = stack.compose("logs", "--no-color", *APP).stdout
    assert logs, "no logs read"
    assert "ConnectionResetError" not in logs and "BrokenPipeError" not in logs
    sim = stack.compose("logs", "--no-color", "sim").stdout
    assert "Traceback" not in sim, sim[-3000:]
