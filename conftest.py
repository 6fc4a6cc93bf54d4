"""Repository-wide test plumbing: tiers by what a test starts (cerebra.testsupport.tiers), the processes'
last lines in a failing test's report (cerebra.testsupport.launcher) and the duration log
(.test-durations.txt, cerebra.testsupport.durations). CEREBRA_TEST_TIMEOUT_SCALE multiplies pytest-timeout's
limit as it does the launcher's start-up deadlines. Package conftests add their fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

from cerebra.common.polling import deadline_scale
from cerebra.testsupport.durations import DurationsPlugin, log_path
from cerebra.testsupport.launcher import LauncherPlugin
from cerebra.testsupport.tiers import TiersPlugin

ROOT = Path(__file__).resolve().parent


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config: pytest.Config) -> None:
    scale = deadline_scale()
    if scale != 1.0 and config.getoption("timeout", None) is None:   # pytest-timeout's per-test limit
        config.option.timeout = float(config.getini("timeout") or 0) * scale or None
    config.pluginmanager.register(TiersPlugin(ROOT), "cerebra-tiers")
    config.pluginmanager.register(LauncherPlugin(), "cerebra-launcher")
    path = log_path(ROOT)
    if path is not None and not hasattr(config, "workerinput"):
        config.pluginmanager.register(DurationsPlugin(path), "cerebra-durations")
