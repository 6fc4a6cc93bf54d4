"""Make the test helpers importable (the repo runs pytest with --import-mode=importlib)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))


# One mobile-base sim of each clock for the whole package (a sim start is seconds; a Reset is cheap and every
# test resets the episode it drives). Test modules take them through their own `sim`-like fixtures.
import pytest
from cerebellum_procs import Proc, start_sim


@pytest.fixture(scope="session")
def shared_lockstep_sim():
    p: Proc = start_sim("--clock", "lockstep")
    yield p
    p.stop()


@pytest.fixture(scope="session")
def shared_realtime_sim():
    p: Proc = start_sim("--clock", "realtime")
    yield p
    p.stop()
