"""The rule brain in closed loop with the real stack: sim (lockstep clock), brain and cerebellum
processes from the `cerebra.cli.procs` factories, episodes driven by `cerebra eval --stack`.

At the service's default brain rate (0.2 Hz; the rule brain's chunks make the cerebellum ask again
when half is played), every episode reaches the cylinder and comes to rest inside the reach window
without touching anything, the cerebellum's safety layer (hard avoid, footprint check, ramp) and
all being the real ones.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from cerebra.common.procs import console_script
from cerebra.common.robot import MOBILE_BASE
from cerebra.testsupport.stack import lockstep_stack

pytestmark = pytest.mark.slow
BRAIN_HZ = 0.2   # the cerebellum's default brain rate
SEEDS = 3


@pytest.fixture(scope="module")
def stack() -> Iterator[str]:
    """sim=...,cerebellum=...,brain=... of a running lockstep stack."""
    with lockstep_stack("rule", BRAIN_HZ) as spec:
        yield spec


@pytest.mark.parametrize("scenario", ["stage1", "stage2"])
def test_rule_brain_reaches_the_cylinder_without_collisions(stack: str, scenario: str, tmp_path: Path) -> None:
    rows = tmp_path / "episodes.json"
    proc = subprocess.run([console_script("cerebra"), "eval", "--stack", stack, "--scenario", scenario,
                           "--episodes", str(SEEDS), "--seed", "0", "--json", str(rows), "--quiet"],
                          capture_output=True, text=True, timeout=540)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    episodes = json.loads(rows.read_text())["episodes"]
    assert [e["seed"] for e in episodes] == list(range(SEEDS))
    for ep in episodes:
        summary = {k: ep[k] for k in ("seed", "outcome", "collisions", "final_distance_m", "sources")}
        assert ep["collisions"] == 0, summary
        assert ep["outcome"] == "success", summary
        assert MOBILE_BASE.hard_avoid_m <= ep["final_distance_m"] <= MOBILE_BASE.reach_m, summary
        assert ep["brain_requests"] > 0 and not ep["brain_failures"], summary
