"""Unit tests of the brain bookkeeping, the scan summary, response parsing and settings."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from cerebellum_helpers import box, cast

from cerebra.cerebellum.actions import ActionCache, BrainSchedule, Cmd
from cerebra.cerebellum.brain import BadResponseError, parse_act_response
from cerebra.cerebellum.clock import tick_wait
from cerebra.cerebellum.image import centre_grey_mean, jpeg_for_brain
from cerebra.cerebellum.loop import CerebellumLoop
from cerebra.cerebellum.scan import digest_scan
from cerebra.cerebellum.settings import CerebellumSettings


def cfg(**kw: Any) -> CerebellumSettings:
    """Settings from defaults and `kw` only (no environment, no command line)."""
    return CerebellumSettings.model_validate(kw)


# ---- realtime tick schedule ----------------------------------------------------------------------

def test_realtime_tick_fires_on_the_observation_and_falls_back_to_the_grid():
    due, w = 10.0, {"early": 0.03, "late": 0.015, "same_rate": True}
    # A fresh observation a little early, or late, starts the tick at once (the twist answers it).
    assert tick_wait(9.98, due, fresh_recv=9.98, **w) == 0.0
    assert tick_wait(10.01, due, fresh_recv=10.008, **w) == 0.0
    # One from long before the window: a same-rate sensor out of phase -> at the window's start
    # (the phase moves toward the sensor's); a faster sensor -> on the grid at `due`.
    assert tick_wait(9.95, due, fresh_recv=9.93, **w) == pytest.approx(0.02)
    assert tick_wait(9.95, due, fresh_recv=9.93, **{**w, "same_rate": False}) == pytest.approx(0.05)
    # One that came just after the last tick (it missed that one): the phase moves the other way,
    # the tick fires `late` past due, so ticks lock onto a sensor running behind them too.
    assert tick_wait(9.95, due, fresh_recv=9.905, last_tick=9.9, **w) == pytest.approx(0.065)
    assert tick_wait(9.95, due, fresh_recv=9.96, last_tick=9.9, **w) == pytest.approx(0.02)
    # None yet: wait past due by at most `late`, then tick anyway (the controller sees the scan age).
    assert tick_wait(9.99, due, fresh_recv=None, **w) == pytest.approx(0.025)
    assert tick_wait(10.02, due, fresh_recv=None, **w) < 0


# ---- freshness ---------------------------------------------------------------------------------

def test_single_action_is_reused_until_it_goes_stale():
    c = ActionCache(freshness_s=6.0, tick_s=0.1)
    c.put_single(Cmd(0.2, 0.1), now=10.0)
    assert c.take(10.1) == (Cmd(0.2, 0.1), pytest.approx(0.1))
    assert c.take(15.9)[0] == Cmd(0.2, 0.1)
    assert c.take(16.0) is None


def test_freshness_zero_derives_from_the_brain_rate():
    assert cfg(action_freshness_s=0, brain_hz=0.2).freshness_s == 5.0     # 1.6 periods = 8 s, capped at 5
    assert cfg(action_freshness_s=0, brain_hz=1.0, brain_timeout_s=1.0, max_image_age_s=0.5).freshness_s == \
        pytest.approx(1.6)
    assert cfg().freshness_s == 6.0


# ---- chunks ------------------------------------------------------------------------------------

def test_chunk_is_played_one_action_per_tick_then_expires():
    c = ActionCache(freshness_s=6.0, tick_s=0.1)
    chunk = [Cmd(0.01 * i, 0.0) for i in range(5)]
    c.put_chunk(chunk, 0.1, now=0.0)
    played = [c.take(0.05 + 0.1 * i) for i in range(6)]
    assert [p[0] for p in played[:5]] == chunk
    assert played[5] is None


def test_chunk_actions_expire_on_their_own_when_ticks_stall():
    c = ActionCache(freshness_s=6.0, tick_s=0.1)
    c.put_chunk([Cmd(0.01 * i, 0.0) for i in range(10)], 0.1, now=0.0)
    assert c.take(0.05)[0] == Cmd(0.0, 0.0)
    # A 0.5 s stall: actions whose slot has passed are dropped, not replayed late.
    got = c.take(0.55)[0]
    assert got.lin >= 0.04 - 1e-9
    assert c.queued() <= 5


def test_chunk_never_outlives_the_freshness_limit():
    c = ActionCache(freshness_s=1.0, tick_s=0.1)
    c.put_chunk([Cmd(0.1, 0)] * 50, 0.1, now=0.0)
    assert c.take(0.95) is not None
    assert c.take(1.0) is None


def test_chunk_overlap_latest_replaces_and_blend_mixes():
    latest = ActionCache(6.0, 0.1, overlap="latest")
    blend = ActionCache(6.0, 0.1, overlap="blend", blend_weight=0.75)
    for c in (latest, blend):
        c.put_chunk([Cmd(0.2, 0.0)] * 4, 0.1, now=0.0)
        c.put_chunk([Cmd(0.0, 1.0)] * 6, 0.1, now=0.01)
    assert latest.take(0.02)[0] == Cmd(0.0, 1.0)
    a = blend.take(0.02)[0]
    assert a.lin == pytest.approx(0.05) and a.ang == pytest.approx(0.75)
    assert [blend.take(0.12 + 0.1 * i)[0] for i in range(5)][-1] == Cmd(0.0, 1.0)   # past the overlap


def test_refill_is_due_when_the_queue_runs_low():
    c = ActionCache(6.0, 0.1)
    assert not c.needs_refill(0.0, 0.5)          # no chunk: the rate timer decides
    c.put_chunk([Cmd(0.1, 0)] * 10, 0.1, now=0.0)
    for i in range(4):
        c.take(0.05 + 0.1 * i)
    assert not c.needs_refill(0.4, 0.5)
    c.take(0.45)
    assert c.needs_refill(0.5, 0.5)


def test_single_response_after_a_chunk_replaces_it():
    c = ActionCache(6.0, 0.1)
    c.put_chunk([Cmd(0.1, 0)] * 10, 0.1, now=0.0)
    c.put_single(Cmd(0.0, 0.5), now=0.2)
    assert c.queued() == 0 and c.take(0.3)[0] == Cmd(0.0, 0.5)


# ---- schedule: rate, single flight, backoff ------------------------------------------------------

def test_schedule_rate_single_flight_and_backoff():
    s = BrainSchedule(period_s=5.0, backoff_s=1.0)
    assert s.due(0.0)
    s.started(0.0)
    assert not s.due(100.0)                      # single flight: nothing while one is out
    s.finished(0.5, ok=True)
    assert not s.due(4.9) and s.due(5.0)
    s.started(5.0)
    s.finished(5.2, ok=False)
    assert not s.due(6.1) and not s.due(6.1, refill=True) and s.due(6.2)
    s.reset()
    assert s.due(6.3)


def test_new_instruction_drops_cached_actions_at_once():
    loop = CerebellumLoop(cfg(brain_url="", sim_addr="127.0.0.1:9"))
    loop.set_instruction("go")
    loop.brain.cache.put_chunk([Cmd(0.1, 0)] * 10, 0.1, now=0.0)
    loop.brain.schedule.started(0.0)
    loop.brain.schedule.finished(0.1, ok=True)
    tag = loop.brain.tag
    loop.set_instruction("turn left")
    assert loop.brain.cache.queued() == 0 and loop.brain.cache.take(0.2) is None
    assert loop.brain.schedule.due(0.2)                # next request at once
    assert loop.brain.tag != tag                      # answers to the old instruction are discarded
    loop.clear_instruction()
    assert loop.current_snapshot().instruction == ""


# ---- scan summary ------------------------------------------------------------------------------

def test_scan_summary_of_a_hand_built_scan():
    r = np.full(360, np.inf)
    r[0:16] = 1.0          # front 0..15 deg
    r[350] = 0.9           # front -10 deg
    r[16] = 0.3            # 16 deg: outside the front sector
    r[90] = 2.0
    r[75] = 1.5            # left sector edge (-15 deg from 90)
    r[270] = 0.05          # below range_min: reported at range_min
    r[180] = 5.0           # beyond range_max: no hit
    s = digest_scan(r, 0.0, math.radians(1.0), 0.12, 3.5, stamp=1.0)
    summ = s.summary(obstacle_distance=0.4, scan_age_s=0.25)
    json.dumps(summ, allow_nan=False)   # strict JSON: no inf/NaN
    assert summ["ok"] is True
    assert summ["front_min_m"] == pytest.approx(0.9)
    assert summ["left_min_m"] == pytest.approx(1.5)
    assert summ["right_min_m"] == pytest.approx(0.12)
    assert summ["global_min_m"] == pytest.approx(0.12)
    assert summ["obstacle_front"] is False
    assert summ["ranges_valid_ratio"] == pytest.approx(21 / 360, abs=1e-4)
    assert summ["scan_age_s"] == pytest.approx(0.25)
    assert summ["angle_max"] == pytest.approx(math.radians(359))
    assert summ["range_min"] == pytest.approx(0.12) and summ["range_max"] == pytest.approx(3.5)
    assert set(summ) >= {"ok", "angle_min", "angle_max", "angle_increment", "range_min", "range_max",
                         "ranges_valid_ratio", "global_min_m", "global_med_m", "front_min_m", "left_min_m",
                         "right_min_m", "obstacle_front", "scan_age_s"}


def test_scan_summary_front_obstacle_and_median():
    s = digest_scan(cast(box(-1.0, -1.0, 0.3, 1.0)), 0.0, math.radians(1.0), 0.12, 3.5, 0.0)
    summ = s.summary(0.4, 0.0)
    assert summ["obstacle_front"] is True and summ["front_min_m"] == pytest.approx(0.3, abs=1e-6)
    assert summ["left_min_m"] == pytest.approx(0.3 / math.cos(math.radians(70)), abs=1e-4)  # front wall at 70 deg
    assert 0.3 < summ["global_med_m"] < 1.5


def test_scan_without_any_hit_is_not_ok_and_says_why():
    s = digest_scan(np.full(360, np.inf), 0.0, math.radians(1.0), 0.12, 3.5, 0.0)
    summ = s.summary(0.4, 0.0)
    assert summ["ok"] is False and summ["reason"] and summ["ranges_valid_ratio"] == 0.0
    json.dumps(summ, allow_nan=False)


# ---- brain response parsing ------------------------------------------------------------------

def test_parse_single_and_chunk_responses():
    a, chunk, dt, model = parse_act_response({"action": {"linear_x": 0.5, "angular_z": -0.2}, "model": "rule"})
    assert (a, chunk, dt, model) == (Cmd(0.5, -0.2), [], None, "rule")
    body = {"action": {"linear_x": 0.1, "angular_z": 0}, "actions": [{"linear_x": 0.1, "angular_z": 0}] * 3,
            "action_dt_s": 0.1}
    a, chunk, dt, _ = parse_act_response(body)
    assert len(chunk) == 3 and dt == 0.1


@pytest.mark.parametrize("body", [
    "go forward", [], {}, {"action": None}, {"action": {"linear_x": "fast", "angular_z": 0}},
    {"action": {"linear_x": 0.1}}, {"action": {"linear_x": float("nan"), "angular_z": 0}},
    {"action": {"linear_x": True, "angular_z": 0}}, {"action": {"linear_x": 0, "angular_z": 0}, "actions": "x"},
    {"action": {"linear_x": 0, "angular_z": 0}, "actions": [{"linear_x": 1}]},
    {"action": {"linear_x": 0, "angular_z": 0}, "action_dt_s": -1},
])
def test_garbage_never_becomes_an_action(body):
    with pytest.raises(BadResponseError):
        parse_act_response(body)


# ---- images ----------------------------------------------------------------------------------

def test_dark_image_mean_and_jpeg_passthrough():
    import cv2

    img = np.full((240, 320, 3), 200, np.uint8)
    img[80:160, 107:213] = 10                   # dark centre third
    ok, enc = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert centre_grey_mean(enc.tobytes()) < 60
    assert centre_grey_mean(b"not an image") is None
    assert jpeg_for_brain(enc.tobytes()) == enc.tobytes()
    ok, png = cv2.imencode(".png", img)
    out = jpeg_for_brain(png.tobytes(), 80)
    assert out is not None and out[:2] == b"\xff\xd8"


def test_settings_from_env_and_flags(monkeypatch):
    from cerebra.common.settings import load_settings

    monkeypatch.setenv("CEREBELLUM_CONTROL_HZ", "20")
    monkeypatch.setenv("CEREBELLUM_BRAIN_URL", "")
    s = load_settings(CerebellumSettings, ["--lockstep", "--chunk-overlap", "blend", "--max-lin", "0.2"])
    assert (s.control_hz, s.brain_url, s.lockstep, s.chunk_overlap, s.max_lin) == (20.0, "", True, "blend", 0.2)
    with pytest.raises(SystemExit):
        load_settings(CerebellumSettings, ["--chunk-overlap", "mean"])
