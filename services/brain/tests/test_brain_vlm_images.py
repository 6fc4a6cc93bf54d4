"""The camera image really reaches the model: checked at start-up from the prompt token counts of
tiny requests without an image and with two of the same size (cloud; a small and a large file:
equal counts above the text-only one = a vision encoder), or the model's capabilities (Ollama /api/show).
CLOUD_IMAGE_CHECK / OLLAMA_IMAGE_CHECK: refuse (default: exit 2 naming the model), warn, off."""

from __future__ import annotations

import pytest
from brain_testutil import stop_brain
from standins.brainproc import brain_log, health_shows, start_listening
from standins.ollama import OllamaStandIn
from standins.openai import OpenAIStandIn

from cerebra.common.net import free_port
from cerebra.testsupport.cli import expect_exit_2

LOOPBACK = ("--host", "127.0.0.1", "--port", "0")


def _cloud_args(srv: OpenAIStandIn) -> tuple[str, ...]:
    return ("--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "text-llm-7b")


def _images_sent(srv: OpenAIStandIn) -> int:
    return sum(1 for p in srv.posts() for m in p.body["messages"] if isinstance(m["content"], list)
               for part in m["content"] if part["type"] == "image_url")


@pytest.mark.parametrize("server", [{"text_only": True}, {"reject_images": True}, {"image_as_text": True}])
def test_a_server_that_drops_or_refuses_images_refuses_to_start(server):
    srv = OpenAIStandIn("openai", **server)
    try:
        expect_exit_2("cerebra-brain", [*LOOPBACK, *_cloud_args(srv)],
                      must_say=["'text-llm-7b' does not see the camera image", "CLOUD_IMAGE_CHECK=warn"])
    finally:
        srv.close()


def test_warn_serves_and_says_so(brain_factory):
    srv = OpenAIStandIn("openai", text_only=True)
    try:
        brain = brain_factory(*_cloud_args(srv), env={"CLOUD_IMAGE_CHECK": "warn"})
        assert brain.client.get("/health").json()["image_check"] == "dropped"
        assert "ERROR" in brain_log(brain) and "does not see the camera image" in brain_log(brain)
        assert brain.act().status_code == 200
    finally:
        srv.close()


def test_off_sends_no_image_probe(brain_factory):
    srv = OpenAIStandIn("openai", text_only=True)
    try:
        brain = brain_factory(*_cloud_args(srv), env={"CLOUD_IMAGE_CHECK": "off"})
        assert _images_sent(srv) == 0
        assert brain.act().status_code == 200 and _images_sent(srv) == 1
        assert brain.client.get("/health").json()["image_check"] == "off"
    finally:
        srv.close()


def test_a_server_without_token_counts_starts_with_the_check_unknown(brain_factory):
    srv = OpenAIStandIn("openai", usage=False)
    try:
        brain = brain_factory(*_cloud_args(srv))
        assert brain.client.get("/health").json()["image_check"] == "unknown"
        assert "cannot tell whether it sees images" in brain_log(brain)
    finally:
        srv.close()


def test_a_vision_server_passes(brain_factory):
    srv = OpenAIStandIn("vllm")
    try:
        brain = brain_factory(*_cloud_args(srv))
        assert brain.client.get("/health").json()["image_check"] == "passed"
    finally:
        srv.close()


def test_checked_when_the_upstream_comes_up_later():
    """Down at start: the check runs once the server answers; a text-only one keeps the brain not ready."""
    port = free_port()
    srv = OpenAIStandIn("openai", text_only=True, port=port, start=False)
    brain = start_listening("--backend", "cloud", "--cloud-base-url", f"http://127.0.0.1:{port}/v1",
                            "--cloud-model", "text-llm-7b")
    try:
        srv.start()
        health = health_shows(brain, "image_check", "dropped", timeout_s=10)
        assert health["ready"] is False and "text-llm-7b" in health["upstream_error"]
        r = brain.act()
        assert r.status_code == 503 and "does not see the camera image" in r.json()["detail"]
    finally:
        stop_brain(brain)
        srv.close()


@pytest.mark.parametrize(("capabilities", "text_only"), [(["completion"], False), (None, True)])
def test_ollama_model_without_vision_refuses_to_start(capabilities, text_only):
    srv = OllamaStandIn(model="llama3.2:1b", capabilities=capabilities, text_only=text_only)
    try:
        expect_exit_2("cerebra-brain", [*LOOPBACK, "--backend", "ollama", "--ollama-url", srv.url, "--ollama-model",
                                        "llama3.2:1b"],
                      must_say=["'llama3.2:1b' does not see the camera image", "OLLAMA_IMAGE_CHECK"])
    finally:
        srv.close()


@pytest.mark.parametrize("capabilities", [["completion", "vision"], None])
def test_ollama_vision_model_passes(brain_factory, capabilities):
    srv = OllamaStandIn(capabilities=capabilities)
    try:
        brain = brain_factory("--backend", "ollama", "--ollama-url", srv.url, "--ollama-model", srv.model)
        assert brain.client.get("/health").json()["image_check"] == "passed"
    finally:
        srv.close()


def test_ollama_model_not_pulled_refuses_to_start():
    srv = OllamaStandIn(model="qwen2.5vl:3b", capabilities=["vision"])
    try:
        expect_exit_2("cerebra-brain", [*LOOPBACK, "--backend", "ollama", "--ollama-url", srv.url, "--ollama-model",
                                        "qwen2.5vl:72b"],
                      must_say=["OLLAMA_MODEL 'qwen2.5vl:72b' is not on the server"])
    finally:
        srv.close()
