"""local-model backend: tiny random Qwen2-VL models built in a temp folder, served through /act."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from brain_testutil import BRAIN

pytestmark = pytest.mark.slow
OFFLINE = {"HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}
SCAN = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 0.93, "left_min_m": 1.2, "right_min_m": 0.6}}


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    pytest.importorskip("transformers")
    from brain_tinymodels import tiny_qwen2_vl

    root = tmp_path_factory.mktemp("vlm")
    return {"answers": tiny_qwen2_vl(root / "answers", answers_json=True),
            "random": tiny_qwen2_vl(root / "random")}


def test_tiny_vlm_answers_through_the_real_path(models, brain_factory):
    """Greedy decoding of the 'answering' model yields JSON actions; the first one is the action."""
    brain = brain_factory("--backend", "local-model", "--local-model-dir", str(models["answers"]),
                          "--local-temperature", "0", "--local-max-new-tokens", "4", env=OFFLINE,
                          ready_timeout_s=240)
    r = brain.act(sensor_context=SCAN)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["action"] == {"linear_x": 0.1, "angular_z": -0.2}
    assert body["model"] == "local:answers" and body["raw"].startswith('{"linear_x": 0.1')
    h = brain.client.get("/health").json()
    assert h["ready"] and h["device"] == "cpu" and h["model_dir"].endswith("answers")


def test_garbage_answer_is_502(models, brain_factory):
    # Greedy: sampling could draw token 0, which this vocabulary maps to a whole JSON action.
    brain = brain_factory("--backend", "local-model", "--local-model-dir", str(models["random"]),
                          "--local-max-new-tokens", "8", "--local-temperature", "0", env=OFFLINE, ready_timeout_s=240)
    r = brain.act()
    assert r.status_code == 502, r.text
    assert "raw text in the brain's log" in r.json()["detail"] and r.json()["raw"] == ""
    assert 'cerebra_brain_parse_failures_total{backend="local-model"} 1.0' in brain.client.get("/metrics").text
    assert brain.client.get("/health").json()["ready"]


def test_bad_model_dir_fails_at_start_up(tmp_path):
    (tmp_path / "empty").mkdir()
    for path in [str(tmp_path / "missing"), str(tmp_path / "empty"), ""]:
        proc = subprocess.run([BRAIN, "--host", "127.0.0.1", "--port", "0", "--backend", "local-model",
                               "--local-model-dir", path], capture_output=True, text=True, timeout=60,
                              env={**os.environ, **OFFLINE})
        assert proc.returncode == 2, proc.stderr
        assert "LOCAL_MODEL_DIR" in proc.stderr


def test_unloadable_model_exits_non_zero(tmp_path):
    bad = tmp_path / "broken"
    bad.mkdir()
    (bad / "config.json").write_text('{"model_type": "no-such-model"}')
    (bad / "tokenizer_config.json").write_text("{}")
    proc = subprocess.run([BRAIN, "--host", "127.0.0.1", "--port", "0", "--backend", "local-model",
                           "--local-model-dir", str(bad)], capture_output=True, text=True, timeout=240,
                          env={**os.environ, **OFFLINE})
    assert proc.returncode == 1
    assert "failed to load" in proc.stderr
