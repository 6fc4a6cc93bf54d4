"""Run a console script and expect it to refuse its configuration (exit status 2)."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Sequence

from cerebra.common.procs import console_script


def expect_exit_2(script: str, args: Sequence[str] = (), env: dict[str, str] | None = None,
                  timeout_s: float = 60.0, must_say: Sequence[str] = ()) -> subprocess.CompletedProcess[str]:
    """Run `script args` with `env` added; assert exit 2, no traceback, and each of `must_say`
    in stderr. Returns the finished process for further checks."""
    proc = subprocess.run([console_script(script), *args], env={**os.environ, **(env or {})},
                          capture_output=True, text=True, timeout=timeout_s)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    for text in must_say:
        assert text in proc.stderr, (text, proc.stderr[-2000:])
    return proc
