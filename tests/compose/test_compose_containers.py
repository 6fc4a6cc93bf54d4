"""What only a real `docker compose up` can show: users, inits, published ports, health (needs --compose)."""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.compose, pytest.mark.slow]
APP = ("sim", "brain", "cerebellum", "gateway")


def containers(stack) -> dict[str, dict]:
    return {c["Config"]["Labels"]["com.docker.compose.service"]: c for c in stack.inspect()}


def test_compose_stack_is_up_and_healthy_without_grafana(stack) -> None:
    health = stack.health()
    assert set(health) == {*APP, "prometheus"}, "Grafana stays out of the CI run (profile in the CI override)"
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
