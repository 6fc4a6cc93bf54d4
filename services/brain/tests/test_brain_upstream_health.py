"""/health tells the truth about a cloud upstream that can never serve as configured: a wrong API key
(401, as `llama-server --api-key` answers generations while GET /v1/models stays public) or a base URL
without /v1 (404) make the brain not ready, naming the setting, instead of "ready" with every /act 502."""

from __future__ import annotations

import time

import pytest
from brain_testutil import jpeg_b64, scene, start_brain, stop_brain
from standins.openai import OpenAIStandIn
from standins.server import Answer

from cerebra.brain.upstream.imagecheck import ImageVerdict
from cerebra.brain.upstream.link import LinkConfig, UpstreamLink, Verdict


@pytest.mark.parametrize("case", ["wrong_key", "no_v1"])
def test_an_upstream_that_refuses_every_generation_is_not_ready(case):
    srv = OpenAIStandIn("llamacpp")
    if case == "wrong_key":
        srv.override = Answer(401, {"error": {"code": 401, "message": "Invalid API Key", "type": "authentication_error"}})
    base = srv.url + ("/v1" if case == "wrong_key" else "")
    brain = start_brain("--backend", "cloud", "--cloud-base-url", base, "--cloud-model", "m", "--cloud-timeout-s", "2",
                        env={"CLOUD_API_KEY": "wrong", "CLOUD_IMAGE_CHECK": "off"}, wait_ready=False)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            r = brain.client.get("/health")
            if r.json().get("upstream_error"):
                break
            time.sleep(0.2)
        body = r.json()
        assert r.status_code == 503 and body["ready"] is False, body
        assert ("CLOUD_API_KEY" if case == "wrong_key" else "/v1") in body["upstream_error"]
        act = brain.client.post("/act", json={"instruction": "go", "image_b64": jpeg_b64(scene())})
        assert act.status_code == 503, act.text
        log = brain.stderr()
        assert "NOT ready" in log or "every /act would fail" in log
        assert "backend cloud ready" not in log
    finally:
        stop_brain(brain)
        srv.close()


class Hooks:
    def __init__(self) -> None:
        self.status = 401

    def alive(self):
        return "up"

    def try_mode(self, mode: str) -> Verdict:
        return Verdict("accepted") if self.status == 200 else Verdict("failed", f"HTTP {self.status}", self.status)

    def check_image(self) -> ImageVerdict:
        return ImageVerdict("passed", "")

    def try_two_images(self) -> Verdict:
        return Verdict("accepted")


def test_the_prober_asks_again_and_becomes_ready_once_the_upstream_accepts():
    hooks = Hooks()
    link = UpstreamLink(LinkConfig("cloud", "m", ("json_schema", "json_object"), None, "off", "CLOUD_IMAGE_CHECK",
                                   auth_hint="CLOUD_API_KEY", recheck_s=0.0), hooks)
    link.start_up()
    assert not link.ready and "CLOUD_API_KEY" in str(link.health()["upstream_error"])
    hooks.status = 200
    link.tick()
    assert link.ready and "upstream_error" not in link.health()
