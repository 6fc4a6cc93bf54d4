"""Seeded scenarios: deterministic, always solvable, sensible distances; stage3 obstacles move."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from cerebra.sim import scenarios
from cerebra.sim.engine import EngineConfig, MobileEngine


@pytest.mark.parametrize("scenario", scenarios.SCENARIOS)
def test_layouts_solvable_and_clear(scenario: str) -> None:
    starts = set()
    for seed in range(25):
        lay = scenarios.generate(scenario, seed)
        assert scenarios.solvable(lay)
        sx, sy, _ = lay.start
        starts.add((round(sx, 3), round(sy, 3)))
        assert math.hypot(lay.target.x - sx, lay.target.y - sy) >= scenarios.MIN_START_TARGET
        pts = (np.array([sx, lay.target.x]), np.array([sy, lay.target.y]))
        for o in lay.obstacles:
            d = o.distance(*pts)
            assert d[0] >= scenarios.CLEAR_START and d[1] >= scenarios.CLEAR_TARGET
        assert abs(sx) < lay.half_x and abs(sy) < lay.half_y
        if scenario == "stage1":
            assert not lay.obstacles and len(lay.walls) == 4
        if scenario in ("stage2", "stage3"):
            assert lay.obstacles
        if scenario == "stage3":
            assert any(o.moving for o in lay.obstacles)
        if scenario == "stage4":
            assert len(lay.walls) > 4
    assert len(starts) == 25  # randomised from the seed


def test_same_seed_same_layout() -> None:
    a, b = scenarios.generate("stage2", 5), scenarios.generate("stage2", 5)
    assert scenarios.layout_xml(a) == scenarios.layout_xml(b)
    assert scenarios.layout_xml(a) != scenarios.layout_xml(scenarios.generate("stage2", 6))


def test_unsolvable_layout_is_detected() -> None:
    lay = scenarios.generate("stage1", 0)
    t = lay.target
    ring = [scenarios.Shape(f"obstacle_{i}", "box", t.x + 0.7 * math.cos(a), t.y + 0.7 * math.sin(a),
                            yaw=a, half_x=0.05, half_y=0.3) for i, a in enumerate(np.linspace(0, 2 * math.pi, 9)[:-1])]
    lay.obstacles = ring
    assert not scenarios.solvable(lay)


def test_unknown_scenario_rejected() -> None:
    with pytest.raises(ValueError, match="unknown scenario"):
        scenarios.generate("stage5", 0)


def test_stage3_obstacles_move_and_arena_reports_them() -> None:
    e = MobileEngine(EngineConfig(clock="lockstep"), "stage3", 2)
    try:
        arena = e.arena()
        moving = [o.name for o in arena.obstacles if o.moving]
        assert moving and arena.time_limit_s == 90 and arena.robot_radius == pytest.approx(0.257)
        before = {o.name: (o.x, o.y) for o in e.ground_truth().obstacles}
        moved = dict.fromkeys(before, 0.0)
        for _ in range(100):
            e.send_twist(0.0, 0.0)
            for o in e.ground_truth().obstacles:
                moved[o.name] = max(moved[o.name], math.dist(before[o.name], (o.x, o.y)))
        for o in arena.obstacles:
            assert (moved[o.name] > 0.1) == o.moving
        # The physical (mocap) bodies are where the ground truth says.
        w = e.world
        for o, k in zip(w.moving, w.mocap_ids, strict=True):
            assert tuple(w.data.mocap_pos[k, :2]) == pytest.approx(o.pos_at(float(w.data.time)), abs=0.01)
    finally:
        e.stop()
