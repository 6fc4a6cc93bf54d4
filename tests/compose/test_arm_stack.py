"""The arm stack in containers: docker-compose.yml + docker-compose.arm.yml (+ the CI override), the same
images as the mobile stack. Brought up under its own project, torn down after this module.

Checks what a user of the arm stack sees through the gateway: the sim serves the arm, a Reset of `lift`,
both camera frames, the arm state, and an instruction the cerebellum ticks on as the arm (holding it still:
this stack has no brain)."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import grpc
import numpy as np
import pytest

from cerebra.common.arm import ARM
from cerebra.v1 import sim_pb2, sim_pb2_grpc

pytestmark = pytest.mark.compose
ROOT = Path(__file__).resolve().parents[2]
APP = ("sim", "brain", "cerebellum", "gateway")  # Prometheus and friends are the mobile suite's business


def _root_conftest(config: pytest.Config) -> Any:
    """tests/conftest.py as pytest loaded it (test modules cannot import it under --import-mode=importlib)."""
    want = str(ROOT / "tests" / "conftest.py")
    return next(p for p in config.pluginmanager.get_plugins() if getattr(p, "__file__", None) == want)


def arm_stack_class(root: Any) -> type:
    class ArmComposeStack(root.ComposeStack):  # type: ignore[misc]
        """The arm override on top of the user's file and the CI override; only the four app services."""

        FILES = ("docker-compose.yml", "docker-compose.arm.yml", "tests/compose/docker-compose.ci.yml")

        def __init__(self) -> None:  # the parent's start-up, for the app services only
            self.project = f"cerebra-test-arm-{os.getpid()}"
            self.cmd = [*root.compose_command(), "--project-name", self.project, "--project-directory", str(ROOT)]
            for f in self.FILES:
                self.cmd += ["-f", str(ROOT / f)]
            self.env = {**os.environ, "CEREBRA_GATEWAY_PUBLISH": "127.0.0.1::8080",
                        "CEREBRA_SIM_PUBLISH": "127.0.0.1::50051", "CEREBRA_PROMETHEUS_PUBLISH": "127.0.0.1::9090"}
            self.env.pop("SIM_SCENARIO", None)
            self.timings: dict[str, float] = {}
            t0 = time.monotonic()
            self.compose("build", *APP, timeout_s=3600)
            self.timings["build_s"] = time.monotonic() - t0
            try:
                t0 = time.monotonic()
                self.compose("up", "-d", "--no-build", "gateway", timeout_s=600)  # and what it depends on
                root.wait_until(self._all_healthy, 300, "the arm stack's containers healthy")
                self.timings["up_healthy_s"] = time.monotonic() - t0
                self.gateway_url = "http://" + self.port("gateway", 8080)
                self.sim_addr = self.port("sim", 50051)
            except BaseException:
                print(self.logs(), file=sys.stderr)
                self.close()
                raise

    return ArmComposeStack


@pytest.fixture(scope="module")
def arm_stack(request: pytest.FixtureRequest) -> Iterator[Any]:
    root = _root_conftest(request.config)
    s = arm_stack_class(root)()
    try:
        yield s
    finally:
        s.close()


def _jpeg_size(jpeg: bytes) -> tuple[int, int]:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None, "not a JPEG"
    return img.shape[1], img.shape[0]


def _jpeg(url: str) -> bytes:
    import urllib.request

    with urllib.request.urlopen(url, timeout=10) as resp:
        assert resp.headers["Content-Type"] == "image/jpeg"
        return resp.read()


def test_arm_stack_resets_lift_and_shows_both_frames_and_the_state(arm_stack: Any) -> None:
    status, spec = arm_stack.get("/spec")
    assert status == 200 and spec["kind"] == "arm" and spec["name"] == ARM.name, spec
    with grpc.insecure_channel(arm_stack.sim_addr) as ch:
        episode = sim_pb2_grpc.SimStub(ch).Reset(sim_pb2.ResetRequest(scenario="lift", seed=3), timeout=60).episode_id
    assert episode.startswith("lift")
    scan = arm_stack.wait_until(lambda: (s := arm_stack.get("/scan")[1]) and s["episode_id"] == episode and s,
                                60, "the gateway to see the new lift episode")
    assert scan["state"]["names"] == list(ARM.state_names) and len(scan["state"]["values"]) == len(ARM.state_names)
    assert scan["frames"] == []   # /scan subscribes without images (frames on demand); the cameras are /camera.jpg's
    frames = {cam["name"]: _jpeg(f"{arm_stack.gateway_url}/camera.jpg?name={cam['name']}") for cam in spec["cameras"]}
    assert list(frames) == list(ARM.camera_names)
    for cam in spec["cameras"]:
        assert _jpeg_size(frames[cam["name"]]) == (cam["width"], cam["height"])
    assert frames["agentview"] != frames["robot0_eye_in_hand"]


def test_arm_stack_instruction_ticks_the_cerebellum_as_the_arm(arm_stack: Any) -> None:
    status, ack = arm_stack.post("/instruction", {"text": "lift the cube"})
    assert status == 202, ack
    try:
        first = arm_stack.wait_until(lambda: (s := arm_stack.get("/status")[1])["instruction"] == "lift the cube"
                                     and s, 30, "the instruction in the cerebellum's status")
        later = arm_stack.wait_until(
            lambda: (s := arm_stack.get("/status")[1])["loop"]["ticks"] > first["loop"]["ticks"] and s,
            30, "the cerebellum to tick")
        assert later["robot_kind"] == "arm" and later["state"]["names"] == list(ARM.state_names), later
        # no brain in this stack: the cerebellum holds the arm (the zero action), counted as watchdog ticks
        held = arm_stack.wait_until(lambda: (s := arm_stack.get("/status")[1])["interventions"].get("watchdog")
                                    and s, 30, "the cerebellum to hold the arm without a brain")
        assert held["source"] == "fallback" and held["last_action"] == [0.0] * ARM.action_dim, held
    finally:
        assert arm_stack.post("/stop")[0] == 200
