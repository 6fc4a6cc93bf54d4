"""The processes of the cerebellum's benchmarks (bench.py, armbench.py): cerebra-sim's command and a
child process started and read until its ready line."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path


def sim_command() -> str:
    """cerebra-sim beside this interpreter, else on PATH."""
    sim_exe = Path(sys.executable).with_name("cerebra-sim")
    return str(sim_exe) if sim_exe.exists() else (shutil.which("cerebra-sim") or "cerebra-sim")


def spawn(argv: list[str], pattern: str, stream: str) -> tuple[subprocess.Popen, re.Match]:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE if stream == "stdout" else subprocess.DEVNULL,
                            stderr=subprocess.PIPE if stream == "stderr" else subprocess.DEVNULL, text=True, env=env)
    pipe = proc.stdout if stream == "stdout" else proc.stderr
    assert pipe is not None
    rx = re.compile(pattern)
    for line in pipe:
        m = rx.search(line)
        if m:
            threading.Thread(target=lambda: [None for _ in pipe], daemon=True).start()
            return proc, m
    raise SystemExit(f"{argv[0]} exited before it was ready")
