"""Structured output against each server family's dialect (stand-ins in tests/standins): the brain
probes which response format the server accepts, uses it, and no refusal reaches a caller."""

from __future__ import annotations

import pytest
from brain_testutil import Brain
from standins.brainproc import brain_log, health_shows
from standins.ollama import OllamaStandIn
from standins.openai import OpenAIStandIn
from standins.server import Answer


def _cloud(brain_factory, srv: OpenAIStandIn, *extra: str, env: dict[str, str] | None = None) -> Brain:
    return brain_factory("--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "m", *extra,
                         env=env)


def _act_formats(srv: OpenAIStandIn) -> list[object]:
    """response_format of each /act request (those carrying the camera image, not the probes)."""
    return [p.body.get("response_format") for p in srv.posts("/chat/completions")
            if "camera image" in p.body["messages"][0]["content"]]


@pytest.mark.parametrize(("dialect", "mode", "wire"), [
    ("openai", "json_schema", "json_schema"),
    ("vllm", "json_schema", "json_schema"),
    ("sglang", "json_schema", "json_schema"),
    ("lmstudio", "json_schema", "json_schema"),
    ("llamacpp", "json_object_schema", "json_object"),
    ("llamacpp_python", "json_object_schema", "json_object"),
    ("plain", "none", None),
])
def test_default_settings_use_the_mode_the_server_accepts(brain_factory, dialect, mode, wire):
    srv = OpenAIStandIn(dialect)
    try:
        brain = _cloud(brain_factory, srv)
        answers = [brain.act() for _ in range(3)]
        assert [r.status_code for r in answers] == [200, 200, 200], answers[0].text
        assert brain.client.get("/health").json()["response_format"] == mode
        sent = _act_formats(srv)
        assert len(sent) == 3
        assert all((rf or {}).get("type") == wire for rf in sent if isinstance(rf, dict)) and (
            wire is not None or sent == [None, None, None])
        if mode == "json_object_schema":
            assert all(rf["schema"]["required"] == ["linear_x", "angular_z", "done"] for rf in sent)
    finally:
        srv.close()


def test_a_refusal_mid_run_reprobes_and_the_caller_never_sees_it(brain_factory):
    srv = OpenAIStandIn("openai")
    try:
        brain = _cloud(brain_factory, srv)
        assert brain.act().status_code == 200
        srv.dialect = "llamacpp"   # e.g. the server was swapped behind the same URL
        r = brain.act()
        assert r.status_code == 200, r.text
        health_shows(brain, "response_format", "json_object_schema")
        assert "refuses response format json_schema" in brain_log(brain)
    finally:
        srv.close()


def test_a_400_about_something_else_keeps_the_mode_and_is_a_generic_502(brain_factory):
    srv = OpenAIStandIn("vllm")
    try:
        brain = _cloud(brain_factory, srv)
        srv.override = Answer(400, {"error": {"message": "This model's maximum context length is 4096 tokens",
                                              "type": "BadRequestError", "param": None, "code": 400}})
        chat_only = OpenAIStandIn.route

        def route(method, path, body):   # the override hits /act requests only; probes still pass
            if body and "camera image" not in body["messages"][0]["content"]:
                saved, srv.override = srv.override, None
                try:
                    return chat_only(srv, method, path, body)
                finally:
                    srv.override = saved
            return chat_only(srv, method, path, body)

        srv.route = route
        r = brain.act()
        assert r.status_code == 502 and "HTTP 400" in r.json()["detail"] and "context length" not in r.text
        assert "keeps" not in brain_log(brain) and "from now on" not in brain_log(brain)
        assert brain.client.get("/health").json()["response_format"] == "json_schema"
    finally:
        srv.close()


def test_forced_none_never_sends_a_response_format(brain_factory):
    srv = OpenAIStandIn("openai")
    try:
        brain = _cloud(brain_factory, srv, "--cloud-response-format", "none")
        assert brain.act().status_code == 200
        assert all("response_format" not in p.body for p in srv.posts())
        assert brain.client.get("/health").json()["response_format"] == "none"
    finally:
        srv.close()


def test_forced_json_schema_against_llamacpp_is_an_honest_502_without_the_body(brain_factory):
    srv = OpenAIStandIn("llamacpp")
    try:
        brain = _cloud(brain_factory, srv, "--cloud-response-format", "json_schema")
        r = brain.act()
        assert r.status_code == 502 and "HTTP 500" in r.json()["detail"]
        assert "must be one of" not in r.text
        assert brain.client.get("/health").json()["response_format"] == "json_schema"
    finally:
        srv.close()


@pytest.mark.parametrize(("old", "mode", "wire"), [(False, "schema", dict), (True, "json", str)])
def test_ollama_format_schema_or_json_on_older_servers(brain_factory, old, mode, wire):
    srv = OllamaStandIn(capabilities=["completion", "vision"], old=old)
    try:
        brain = brain_factory("--backend", "ollama", "--ollama-url", srv.url, "--ollama-model", srv.model)
        assert brain.act().status_code == 200
        assert brain.client.get("/health").json()["response_format"] == mode
        assert isinstance(srv.posts("/api/chat")[-1].body["format"], wire)
    finally:
        srv.close()
