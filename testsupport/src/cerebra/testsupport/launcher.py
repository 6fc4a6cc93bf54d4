"""The tests' side of the one process launcher (cerebra.common.procs.ServiceProcess): a failing test's report
carries the last lines of every service process it started and of every one still running (a session's sim,
say), and whatever a test left running is stopped at the end of the session."""

from __future__ import annotations

from collections.abc import Generator

import pytest

from cerebra.common.procs import ServiceProcess

LINES = 40
MAX_PROCESSES = 8


def report_section(since: int, lines: int = LINES, limit: int = MAX_PROCESSES) -> str:
    """The output of processes started after index `since` of ServiceProcess.started, and of those alive."""
    picked = [p for i, p in enumerate(ServiceProcess.started) if i >= since or p.alive()]
    parts = []
    for p in picked[-limit:]:
        state = "running" if p.alive() else f"exited {p.returncode()}"
        ports = f" ports {p.ports}" if p.ports else ""
        parts.append(f"--- {p.name} (pid {p.proc.pid if p.proc else '?'}, {state}{ports}) ---\n{p.output(lines)}")
    return "\n".join(parts)


class LauncherPlugin:
    def __init__(self) -> None:
        self.since = 0

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_makereport(self, item: pytest.Item,
                                  call: pytest.CallInfo[None]) -> Generator[None, pytest.TestReport, pytest.TestReport]:
        report = yield
        if report.failed and ServiceProcess.started:
            text = report_section(self.since)
            if text:
                report.sections.append(("cerebra processes (last lines)", text))
        return report

    def pytest_runtest_logstart(self) -> None:
        self.since = len(ServiceProcess.started)

    def pytest_sessionfinish(self) -> None:
        for p in ServiceProcess.started:
            if p.alive():
                p.stop(5.0)


def pytest_configure(config: pytest.Config) -> None:
    """`-p cerebra.testsupport.launcher` (a pytest run outside this repository's conftest)."""
    if not config.pluginmanager.has_plugin("cerebra-launcher"):
        config.pluginmanager.register(LauncherPlugin(), "cerebra-launcher")
