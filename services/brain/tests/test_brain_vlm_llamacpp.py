"""The cloud backend against a REAL llama.cpp server (llama-cpp-python's `python -m llama_cpp.server`)
serving a tiny random text-only GGUF model built here. Opt-in (marker `llamacpp`): runs only when
llama_cpp is importable and CEREBRA_LLAMACPP=1, e.g.

    CMAKE_ARGS="-DGGML_NATIVE=OFF" pip install "llama-cpp-python[server]" gguf
    CEREBRA_LLAMACPP=1 .venv/bin/pytest -q services/brain/tests/test_brain_vlm_llamacpp.py

Seen with llama-cpp-python 0.3.38: response_format json_schema -> HTTP 500 ("Input should be 'text'
or 'json_object'"), so the brain settles on json_object + schema; its text-only chat format pastes
an image's data URL into the prompt as text (the image check sees the token count grow with the
file size, or the context overflow: HTTP 400).
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import httpx
import pytest
from standins.brainproc import health_shows
from standins.tiny_gguf import tiny_gguf

from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.testsupport.cli import expect_exit_2

pytestmark = [
    pytest.mark.llamacpp,
    pytest.mark.skipif(os.environ.get("CEREBRA_LLAMACPP") != "1" or importlib.util.find_spec("llama_cpp") is None
                       or importlib.util.find_spec("gguf") is None,
                       reason="opt-in: needs llama-cpp-python[server] and gguf, and CEREBRA_LLAMACPP=1"),
]
MODEL = "tiny-random-llama"


def _serve(model: Path, port: int, log: IO[str]) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "llama_cpp.server", "--model", str(model), "--model_alias", MODEL,
                             "--host", "127.0.0.1", "--port", str(port), "--n_ctx", "16384", "--n_threads", "1"],
                            stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/v1/models"
    wait_until(lambda: httpx.get(url, timeout=1).status_code == 200, 120, "llama_cpp.server", interval_s=0.3,
               swallow=True)
    return proc


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    proc.wait(10)


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    return tiny_gguf(tmp_path_factory.mktemp("gguf") / "tiny.gguf")


@pytest.fixture(scope="module")
def server_log(tmp_path_factory) -> Iterator[IO[str]]:
    with (tmp_path_factory.getbasetemp() / "llama_server.log").open("w") as log:
        yield log


@pytest.fixture(scope="module")
def llama_server(model, server_log) -> Iterator[str]:
    port = free_port()
    proc = _serve(model, port, server_log)
    try:
        yield f"http://127.0.0.1:{port}/v1"
    finally:
        _stop(proc)


def _args(url: str) -> tuple[str, ...]:
    return ("--backend", "cloud", "--cloud-base-url", url, "--cloud-model", MODEL, "--cloud-max-tokens", "48",
            "--cloud-timeout-s", "60")


def test_a_text_only_model_is_refused_at_start_up(llama_server):
    expect_exit_2("cerebra-brain", ["--host", "127.0.0.1", "--port", "0", *_args(llama_server)], timeout_s=180,
                  must_say=[f"'{MODEL}' does not see the camera image"])


def test_structured_output_mode_and_answers(llama_server, brain_factory):
    brain = brain_factory(*_args(llama_server), env={"CLOUD_IMAGE_CHECK": "warn"}, ready_timeout_s=180)
    health = brain.client.get("/health").json()
    assert health["image_check"] == "dropped"
    assert health["response_format"] in ("json_schema", "json_object_schema")
    answers = [brain.act() for _ in range(5)]
    assert {r.status_code for r in answers} <= {200, 502}, [r.text for r in answers]
    for r in answers:
        if r.status_code == 200:
            a = r.json()["action"]
            assert math.isfinite(a["linear_x"]) and math.isfinite(a["angular_z"])
        else:
            assert "HTTP" not in r.json()["detail"]   # a parse failure, never a refused format


def test_the_real_server_going_away_and_coming_back(model, server_log, brain_factory):
    port = free_port()
    proc = _serve(model, port, server_log)
    try:
        brain = brain_factory(*_args(f"http://127.0.0.1:{port}/v1"), env={"CLOUD_IMAGE_CHECK": "off"},
                              ready_timeout_s=180)
        _stop(proc)
        r = brain.act()
        assert r.status_code == 503 and "Retry-After" in r.headers
        health_shows(brain, "ready", False, timeout_s=10)
        proc = _serve(model, port, server_log)
        health_shows(brain, "ready", True, timeout_s=10)
        assert brain.act().status_code in (200, 502)
    finally:
        _stop(proc)
