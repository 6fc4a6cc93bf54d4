"""An interrupted test run leaves no cerebra process behind: Ctrl-C (SIGINT to the run's process group, as a
terminal sends it) and SIGKILL of pytest itself (the parent-death signal ends the services)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from cerebra.common.polling import deadline_scale, wait_until

# A run that starts a sim and a brain through the one launcher, then hangs in the middle of its test.
RUN_PYTEST_WITH_CTRL_C = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                          "import pytest; sys.exit(pytest.main(sys.argv[1:]))")
SUITE = '''
import time
from pathlib import Path
from cerebra.cli.procs import brain_process, sim_process

def test_hangs_with_services_running():
    sim, addr, _ = sim_process(clock="lockstep")
    sim.wait_ready(120)
    brain, url = brain_process("rule")
    brain.wait_ready(120)
    Path("{ready}").write_text("ready")
    time.sleep(600)
'''


def marked_processes(mark: str) -> list[tuple[int, str]]:
    """(pid, command) of every process whose environment carries `mark`."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if mark.encode() in (entry / "environ").read_bytes():
                found.append((int(entry.name), (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()))
        except OSError:
            continue
    return found


@pytest.mark.parametrize("how", ["ctrl-c", "sigkill"])
def test_an_interrupted_run_leaves_no_cerebra_process(tmp_path: Path, how: str) -> None:
    ready = tmp_path / "ready"
    (tmp_path / "test_hang.py").write_text(SUITE.format(ready=ready))
    mark = f"CEREBRA_INTERRUPT_TEST={uuid.uuid4().hex}"
    env = {**os.environ, mark.split("=")[0]: mark.split("=")[1]}
    # As a Ctrl-C in a terminal: SIGINT raises KeyboardInterrupt, also when this suite runs as a background
    # job (which starts its children with SIGINT ignored, and Python then leaves it ignored).
    run = subprocess.Popen([sys.executable, "-c", RUN_PYTEST_WITH_CTRL_C, "-q", "-p", "no:cacheprovider", "-p",
                            "cerebra.testsupport.launcher", "--rootdir", str(tmp_path), "-c", os.devnull,
                            str(tmp_path / "test_hang.py")], cwd=tmp_path, env=env, start_new_session=True,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_until(lambda: ready.exists() or run.poll() is not None, 240 * deadline_scale(), "the services up")
        assert run.poll() is None, run.communicate()[0][-3000:]
        commands = " | ".join(c for _, c in marked_processes(mark))
        assert "bin/cerebra-sim" in commands and "bin/cerebra-brain" in commands, commands
        if how == "ctrl-c":
            os.killpg(run.pid, signal.SIGINT)
            out, _ = run.communicate(timeout=60 * deadline_scale())
            assert "KeyboardInterrupt" in out, out[-3000:]
        else:
            run.kill()
            run.wait(10)
        wait_until(lambda: not marked_processes(mark), 30 * deadline_scale(),
                   "every process of the interrupted run to end")
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait(10)
        for pid, _ in marked_processes(mark):
            os.kill(pid, signal.SIGKILL)
