"""`cerebra up --scenario lift`: the arm stack (robosuite Panda sim, an arm brain or none, cerebellum, gateway).

Argv wiring is checked on the built children; refusals and the running stack with the real console script.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from cerebra.cli import up
from cerebra.common.arm import ARM
from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.common.procs import console_script
from cerebra.testsupport.cli import expect_exit_2


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    up.add_parser(p, "up")
    return p.parse_args(list(argv))


def children(*argv: str, env: dict[str, str] | None = None, monkeypatch: pytest.MonkeyPatch) -> dict[str, up.Child]:
    monkeypatch.delenv("VLA_BACKEND", raising=False)
    for k, v in (env or {}).items():
        monkeypatch.setenv(k, v)
    return {c.svc.name: c for c in up.build_children(parse(*argv))}


def test_an_arm_scenario_starts_the_arm_sim_and_no_brain_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    kids = children("--scenario", "lift", "--sim-port", "0", "--gateway-port", "0", monkeypatch=monkeypatch)
    assert list(kids) == ["sim", "cerebellum", "gateway"]
    sim, cb = list(kids["sim"].svc.argv), list(kids["cerebellum"].svc.argv)
    assert sim[sim.index("--scenario") + 1] == "lift"
    assert cb[cb.index("--brain-url") + 1] == ""
    # a shell's mobile default (VLA_BACKEND=rule) does not make the arm stack fail: still no brain
    kids = children("--scenario", "stack", env={"VLA_BACKEND": "rule"}, monkeypatch=monkeypatch)
    assert "brain" not in kids


@pytest.mark.parametrize("backend", ["lerobot", "adversarial"])
def test_an_arm_brain_is_told_it_drives_the_arm(backend: str, monkeypatch: pytest.MonkeyPatch) -> None:
    kids = children("--scenario", "pick_place_can", "--backend", backend, monkeypatch=monkeypatch)
    brain = kids["brain"].svc
    assert list(brain.argv)[-2:] == ["--backend", backend]
    assert brain.env["LEROBOT_ROBOT"] == "arm" and brain.env["ADVERSARIAL_ROBOT"] == "arm"
    # the mobile base's brain gets neither
    mobile = children("--scenario", "stage2", "--backend", backend, monkeypatch=monkeypatch)["brain"].svc
    assert "LEROBOT_ROBOT" not in mobile.env and "ADVERSARIAL_ROBOT" not in mobile.env


def test_the_mobile_default_is_the_nav_brain_or_vla_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    assert list(children(monkeypatch=monkeypatch)["brain"].svc.argv)[-2:] == ["--backend", "nav"]
    kids = children("--scenario", "stage1", env={"VLA_BACKEND": "rule"}, monkeypatch=monkeypatch)
    assert list(kids["brain"].svc.argv)[-2:] == ["--backend", "rule"]


@pytest.mark.parametrize("backend", ["rule", "nav", "ollama", "cloud", "local-model"])
def test_a_mobile_only_brain_with_an_arm_scenario_exits_2_before_starting(backend: str) -> None:
    port = free_port()  # nothing may start: the port stays free
    proc = expect_exit_2("cerebra", ["up", "--scenario", "lift", "--backend", backend, "--gateway-port", str(port)],
                         must_say=[f"--backend {backend!r} drives only the mobile base", "'lift' is the arm",
                                   "lerobot, adversarial or none"])
    assert "starting" not in proc.stdout


def test_help_lists_the_arm_scenarios() -> None:
    out = subprocess.run([console_script("cerebra"), "up", "--help"], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert ", ".join(ARM.scenarios) in " ".join(out.split())


class ArmUp:
    """`cerebra up --scenario lift --backend adversarial` on free ports, with a state file."""

    def __init__(self) -> None:
        folder = Path(tempfile.mkdtemp(prefix="cerebra-up-arm-"))
        self.state_file, self.log_file = folder / "state.json", folder / "up.log"
        argv = [console_script("cerebra"), "up", "--scenario", "lift", "--seed", "0", "--backend", "adversarial",
                "--state-file", str(self.state_file)]
        for flag in ("--sim-port", "--sim-metrics-port", "--brain-port", "--cerebellum-port",
                     "--cerebellum-metrics-port", "--gateway-port"):
            argv += [flag, "0"]
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
        env.pop("VLA_BACKEND", None)
        with open(self.log_file, "w") as out:
            self.proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)

    def state(self) -> dict[str, Any]:
        return json.loads(self.state_file.read_text())

    def log(self) -> str:
        return self.log_file.read_text(errors="replace")[-6000:]


@pytest.fixture(scope="module")
def arm_up() -> Iterator[ArmUp]:
    u = ArmUp()
    try:
        wait_until(lambda: u.state_file.exists() or u.proc.poll() is not None, 300, "cerebra up (arm) healthy")
        assert u.proc.poll() is None, u.log()
        yield u
    finally:
        if u.proc.poll() is None:
            u.proc.send_signal(signal.SIGTERM)
            try:
                u.proc.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(u.proc.pid, signal.SIGKILL)


@pytest.mark.slow
def test_up_lift_serves_the_arm_through_the_gateway(arm_up: ArmUp) -> None:
    state = arm_up.state()
    assert state["arm"] is True and state["backend"] == "adversarial", state
    services = state["services"]
    # the brain was told it drives the arm: it serves the arm's /act shape only
    health = httpx.get(services["brain"]["urls"]["health"], timeout=10).json()
    assert health["robots"] == ["arm"], health
    gw = state["gateway_url"]
    spec = httpx.get(f"{gw}/spec", timeout=10).json()
    assert spec["kind"] == "arm" and [c["name"] for c in spec["cameras"]] == list(ARM.camera_names)
    for cam in ARM.camera_names:  # both cameras through the gateway, as JPEG
        r = httpx.get(f"{gw}/camera.jpg", params={"name": cam}, timeout=10)
        assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg" and r.content[:2] == b"\xff\xd8"
    scan = httpx.get(f"{gw}/scan", timeout=10).json()
    assert scan["state"]["names"] == list(ARM.state_names) and len(scan["state"]["values"]) == len(ARM.state_names)
    assert httpx.get(f"{gw}/status", timeout=10).status_code == 200


@pytest.mark.slow
def test_up_lift_stops_cleanly_on_sigterm(arm_up: ArmUp) -> None:
    pids = [s["pid"] for s in arm_up.state()["services"].values()]
    arm_up.proc.send_signal(signal.SIGTERM)
    assert arm_up.proc.wait(90) == 0, arm_up.log()
    assert not arm_up.state_file.exists()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
