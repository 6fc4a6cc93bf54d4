"""Repository-wide test plumbing: tiers by what a test starts (cerebra.testsupport.tiers) and the duration
log (.test-durations.txt, cerebra.testsupport.durations). Package conftests add their fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

from cerebra.testsupport.durations import DurationsPlugin, log_path
from cerebra.testsupport.tiers import TiersPlugin

ROOT = Path(__file__).resolve().parent


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(TiersPlugin(ROOT), "cerebra-tiers")
    path = log_path(ROOT)
    if path is not None and not hasattr(config, "workerinput"):
        config.pluginmanager.register(DurationsPlugin(path), "cerebra-durations")
