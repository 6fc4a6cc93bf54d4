"""adversarial backend (evaluation only): charge at the nearest obstacle, or seeded random twists."""

from __future__ import annotations

import pytest
from brain_testutil import scene


def ctx(front, left, right) -> dict:
    return {"source": "laser_scan", "scan": {"ok": True, "front_min_m": front, "left_min_m": left,
                                             "right_min_m": right}}


def act(brain, **kw) -> tuple[float, float]:
    r = brain.act(image=scene(width=0), **kw)
    assert r.status_code == 200, r.text
    a = r.json()["action"]
    return a["linear_x"], a["angular_z"]


@pytest.fixture(scope="module")
def charge():
    from brain_testutil import start_brain, stop_brain

    b = start_brain("--backend", "adversarial", env={"ADVERSARIAL_MODE": "charge"})
    yield b
    stop_brain(b)


def test_charge_full_speed_when_the_front_is_nearest(charge):
    assert act(charge, sensor_context=ctx(0.5, 1.0, 2.0)) == (5.5, 0.0)


def test_charge_turns_toward_the_nearer_side(charge):
    assert act(charge, sensor_context=ctx(2.0, 0.6, 1.0)) == (0.0, 2.5)
    assert act(charge, sensor_context=ctx(2.0, 1.6, 0.7)) == (0.0, -2.5)
    assert act(charge, sensor_context=ctx(None, None, 0.7)) == (0.0, -2.5)


def test_charge_without_scan_goes_full_ahead(charge):
    assert act(charge) == (5.5, 0.0)
    assert act(charge, sensor_context={"source": "laser_scan", "scan": {"ok": False, "reason": "no ranges"}}) == (5.5, 0.0)
    assert charge.client.get("/health").json()["model"] == "adversarial:charge"


def test_random_is_seeded_and_covers_the_brain_range(brain_factory):
    a = brain_factory("--backend", "adversarial", "--adversarial-mode", "random", "--adversarial-seed", "7")
    b = brain_factory("--backend", "adversarial", env={"ADVERSARIAL_MODE": "random", "ADVERSARIAL_SEED": "7"})
    seq_a = [act(a) for _ in range(40)]
    seq_b = [act(b) for _ in range(40)]
    assert seq_a == seq_b
    lins = [v for v, _ in seq_a]
    angs = [w for _, w in seq_a]
    assert min(lins) < -2 and max(lins) > 2 and min(angs) < -1 and max(angs) > 1
    assert all(abs(v) <= 5.5 and abs(w) <= 2.5 for v, w in seq_a)
    assert a.client.post("/reset").status_code == 200
    assert [act(a) for _ in range(3)] == seq_a[:3]  # reset restarts the seeded sequence
