"""The nav brain in closed loop with the real stack on the maze stage (stage4): sim (lockstep), brain and
cerebellum from the `cerebra.cli.procs` factories, episodes driven by `cerebra eval --stack`.

The inner walls hide the target from the start, so the episode is only won by mapping, exploring,
remembering and planning: the stateless servo alone times out on these seeds.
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
BRAIN_HZ = 2.0   # cerebra eval's default rate
SEEDS = 2


@pytest.fixture(scope="module")
def stack() -> Iterator[str]:
    with lockstep_stack("nav", BRAIN_HZ) as spec:
        yield spec


def test_nav_brain_solves_the_maze_without_collisions(stack: str, tmp_path: Path) -> None:
    rows = tmp_path / "episodes.json"
    proc = subprocess.run([console_script("cerebra"), "eval", "--stack", stack, "--scenario", "stage4",
                           "--episodes", str(SEEDS), "--seed", "0", "--json", str(rows), "--quiet"],
                          capture_output=True, text=True, timeout=540)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    episodes = json.loads(rows.read_text())["episodes"]
    assert [e["seed"] for e in episodes] == list(range(SEEDS))
    for ep in episodes:
        summary = {k: ep[k] for k in ("seed", "outcome", "collisions", "final_distance_m", "sources")}
        assert ep["collisions"] == 0, summary
        assert ep["outcome"] == "success", summary
        assert ep["final_distance_m"] <= MOBILE_BASE.reach_m, summary
        assert ep["brain_requests"] > 0 and not ep["brain_failures"], summary
