"""Run a console script and expect it to refuse its configuration (exit status 2): as a process (the one test
per refusal kind that shows what a user sees), or in this process through the script's `main` (the rest)."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import subprocess
from collections.abc import Callable, Iterator, Sequence
from unittest import mock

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


@contextlib.contextmanager
def _root_logging_kept() -> Iterator[None]:
    """A service's main() configures root logging; put pytest's back afterwards."""
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    try:
        yield
    finally:
        root.handlers[:] = handlers
        root.setLevel(level)


def expect_exit_2_in_process(main: Callable[[list[str]], int], args: Sequence[str] = (),
                             env: dict[str, str] | None = None, must_say: Sequence[str] = ()) -> str:
    """Call a console script's `main(args)` here, with `env` added: assert it refuses with 2 (returned or
    raised as SystemExit) before serving, and says each of `must_say` on stderr. Returns its stderr.
    Only for configurations it refuses: a good one would start serving."""
    err = io.StringIO()
    with mock.patch.dict(os.environ, env or {}), _root_logging_kept(), contextlib.redirect_stderr(err):
        try:
            code: object = main(list(args))
        except SystemExit as exit_:
            code = exit_.code
    text = err.getvalue()
    assert code == 2, (code, text[-2000:])
    assert "Traceback" not in text, text[-2000:]
    for needle in must_say:
        assert needle in text, (needle, text[-2000:])
    return text
