"""Start-up: settings from env (the contract's names) and flags, validated with messages that name the setting."""

from __future__ import annotations

import os

import pytest

from cerebra.brain.settings import BrainSettings
from cerebra.common import scan
from cerebra.common.settings import load_settings
from cerebra.testsupport.cli import expect_exit_2


def test_spec_env_names_and_defaults(monkeypatch):
    for k in list(os.environ):
        if k.startswith(("VLA_", "OLLAMA_", "CLOUD_", "LOCAL_", "LEROBOT_", "BRAIN_")):
            monkeypatch.delenv(k)
    s = load_settings(BrainSettings, [])
    assert (s.backend, s.port, s.max_lin, s.max_ang) == ("nav", 8000, 5.5, 2.5)
    assert (s.local_max_new_tokens, s.local_top_p, s.local_temperature) == (64, 0.9, 0.7)
    assert (s.ollama_url, s.ollama_model, s.ollama_timeout_s) == ("http://127.0.0.1:11434", "qwen2.5vl", 20.0)
    assert (s.cloud_timeout_s, s.cloud_max_tokens, s.cloud_temperature) == (30.0, 1024, 0.2)
    assert s.max_body_bytes == 8 * 1024 * 1024 and s.max_pixels == 4_000_000
    assert (s.lerobot_scan_front_deg, s.lerobot_scan_side_deg) == (scan.FRONT_DEG, scan.SIDE_DEG)
    assert s.lerobot_state_defaults == "" and s.refusal_rate > 0 and s.body_timeout_s > 0
    monkeypatch.setenv("VLA_BACKEND", "ollama")
    monkeypatch.setenv("VLA_MAX_LIN", "1.5")
    monkeypatch.setenv("OLLAMA_MODEL", "llava")
    monkeypatch.setenv("BRAIN_PORT", "9000")
    s = load_settings(BrainSettings, [])
    assert (s.backend, s.max_lin, s.ollama_model, s.port) == ("ollama", 1.5, "llava", 9000)
    s = load_settings(BrainSettings, ["--backend", "cloud", "--max-lin", "2"])
    assert (s.backend, s.max_lin) == ("cloud", 2.0)  # flags win


def test_unknown_backend_exits_2_naming_the_setting():
    expect_exit_2("cerebra-brain", ["--port", "0", "--backend", "telepathy"], must_say=["--backend", "telepathy"])


@pytest.mark.parametrize(("args", "env", "needle"), [
    (["--backend", "cloud"], {"CLOUD_BASE_URL": "", "CLOUD_MODEL": "m"}, "CLOUD_BASE_URL"),
    (["--backend", "cloud", "--cloud-base-url", "http://x/v1"], {"CLOUD_MODEL": ""}, "CLOUD_MODEL"),
    (["--backend", "ollama", "--ollama-url", "ftp://nowhere"], {}, "ollama_url"),
    (["--max-lin", "-1"], {}, "max_lin"),
])
def test_bad_backend_settings_fail_at_start_up(args, env, needle):
    expect_exit_2("cerebra-brain", ["--port", "0", *args], env=env, must_say=[needle])


def test_cloud_key_is_not_printed_on_bad_settings():
    proc = expect_exit_2("cerebra-brain", ["--port", "0", "--backend", "cloud", "--max-lin", "x"],
                         env={"CLOUD_API_KEY": "sk-hidden-999"})
    assert "sk-hidden-999" not in proc.stderr + proc.stdout


def test_rule_brain_does_not_import_torch(brain_factory):
    """The light default: a rule brain never loads torch or transformers."""
    brain = brain_factory("--backend", "rule")
    assert brain.act().status_code == 200
    worker = brain.client.get("/health").json()["pid"]   # the process that loaded the backend, not a supervisor
    with open(f"/proc/{worker}/maps") as f:
        maps = f.read()
    assert "libtorch" not in maps and "torch/lib" not in maps
