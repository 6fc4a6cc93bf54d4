"""A duration log written at the end of every pytest run (interrupted ones too): the slowest tests and
files, so the next regression is visible. Default file: .test-durations.txt at the repository root
(CEREBRA_TEST_DURATIONS=path to move it, =off to turn it off)."""

from __future__ import annotations

import os
import time
from collections import defaultdict
from pathlib import Path

import pytest

SLOWEST = 30


def render(per_test: dict[str, float], wall_s: float, header: str, slowest: int = SLOWEST) -> str:
    """The log's text: a header line, the `slowest` tests, then every file by its total (seconds)."""
    per_file: dict[str, float] = defaultdict(float)
    for nodeid, s in per_test.items():
        per_file[nodeid.split("::", 1)[0]] += s
    lines = [f"# {header}", f"# {len(per_test)} tests, {sum(per_test.values()):.1f} s in tests, {wall_s:.1f} s wall",
             f"# slowest {min(slowest, len(per_test))} tests (setup + call + teardown, s)"]
    for nodeid, s in sorted(per_test.items(), key=lambda kv: -kv[1])[:slowest]:
        lines.append(f"{s:9.2f}  {nodeid}")
    lines.append("# files by total (s)")
    for path, s in sorted(per_file.items(), key=lambda kv: -kv[1]):
        lines.append(f"{s:9.2f}  {path}")
    return "\n".join(lines) + "\n"


class DurationsPlugin:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.per_test: dict[str, float] = defaultdict(float)
        self.t0 = time.monotonic()

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        self.per_test[report.nodeid] += report.duration

    @pytest.hookimpl(trylast=True)
    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        if not self.per_test:
            return
        args = " ".join(session.config.invocation_params.args) or "(testpaths)"
        load = " ".join(f"{x:.1f}" for x in os.getloadavg())
        header = (f"{time.strftime('%Y-%m-%d %H:%M:%S')} pytest {args} -> exit {int(exitstatus)}, "
                  f"load average {load}, {os.cpu_count()} CPUs")
        try:
            self.path.write_text(render(dict(self.per_test), time.monotonic() - self.t0, header))
        except OSError:
            pass


def log_path(root: Path) -> Path | None:
    value = os.environ.get("CEREBRA_TEST_DURATIONS", "")
    if value.lower() in ("off", "0", "no"):
        return None
    return Path(value) if value else root / ".test-durations.txt"
