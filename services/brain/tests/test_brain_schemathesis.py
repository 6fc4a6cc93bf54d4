"""The brain's OpenAPI document tells the truth: `schemathesis run --checks all` with default settings (no
configuration file, no hooks) against a real rule brain over loopback (every operation, every check, a
bounded budget). Schema-valid base64 whose pixels are no image is answered 200 with `image_error`, not
refused (no JSON Schema can say "decodable"), so positive data is accepted as the default check expects."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def schemathesis_all_checks(url: str, max_examples: int, cwd: Path) -> subprocess.CompletedProcess[str]:
    """`schemathesis run --checks all` on `url`'s document with default settings (run in an empty `cwd`,
    so no schemathesis.toml applies)."""
    exe = os.path.join(os.path.dirname(sys.executable), "schemathesis")
    return subprocess.run([exe, "run", f"{url}/openapi.json", "--checks", "all", "--workers", "1",
                           "--max-examples", str(max_examples), "--seed", "1", "--request-timeout", "10",
                           "--suppress-health-check", "too_slow"],
                          capture_output=True, text=True, timeout=100, cwd=cwd,
                          env={**os.environ, "NO_COLOR": "1", "SCHEMATHESIS_HOOKS": ""})


def test_schemathesis_all_checks_pass_with_default_settings(brain_factory, tmp_path: Path) -> None:
    brain = brain_factory("--backend", "rule", "--workers", "1")
    proc = schemathesis_all_checks(brain.url, 100, tmp_path)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    assert "4 selected / 4 total" in proc.stdout or "Selected: 4/4" in proc.stdout   # /act, /health, /reset, /metrics
