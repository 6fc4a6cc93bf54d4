"""The brain's OpenAPI document tells the truth: `schemathesis run --checks all` against a real rule
brain over loopback (every operation, every check, a bounded budget)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

# A schema-valid image_b64 can still hold bytes that are no JPEG or PNG: that 400 is documented and
# no JSON Schema can rule it out, so positive data may meet it. Anything else (5xx included) fails.
CONFIG = """\
[checks.positive_data_acceptance]
expected-statuses = ["2xx", "400"]
"""


def test_schemathesis_all_checks_pass(brain_factory, tmp_path: Path) -> None:
    brain = brain_factory("--backend", "rule", "--workers", "1")
    config = tmp_path / "schemathesis.toml"
    config.write_text(CONFIG)
    exe = os.path.join(os.path.dirname(sys.executable), "schemathesis")
    proc = subprocess.run([exe, "--config-file", str(config), "run", f"{brain.url}/openapi.json", "--checks", "all",
                           "--workers", "1", "--max-examples", "100", "--seed", "1",
                           "--request-timeout", "10", "--suppress-health-check", "too_slow"],
                          capture_output=True, text=True, timeout=100, cwd=tmp_path,
                          env={**os.environ, "NO_COLOR": "1", "SCHEMATHESIS_HOOKS": ""})
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    assert "4 selected / 4 total" in proc.stdout   # /act, /health, /reset, /metrics were all tested
