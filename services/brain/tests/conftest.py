"""Fixtures for the brain tests (helpers live in brain_testutil, importable from the tests)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from brain_testutil import Brain, start_brain, stop_brain


@pytest.fixture
def brain_factory() -> Iterator[Callable[..., Brain]]:
    started: list[Brain] = []

    def make(*args: str, env: dict[str, str] | None = None, ready_timeout_s: float = 60.0) -> Brain:
        b = start_brain(*args, env=env, ready_timeout_s=ready_timeout_s)
        started.append(b)
        return b

    yield make
    for b in started:
        stop_brain(b)


@pytest.fixture(scope="module")
def rule_brain() -> Iterator[Brain]:
    b = start_brain("--backend", "rule")
    yield b
    stop_brain(b)


