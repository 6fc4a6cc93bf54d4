"""The strict action parser (vlm.parse_action) over every way a model can spell a number.

Whatever the model writes, the parser gives a finite action inside the brain range or a
ModelOutputError (a 502 counted as a parse failure), never another exception.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cerebra.brain import vlm
from cerebra.brain.policy import Action, ModelOutputError
from cerebra.common.robot import MOBILE_BASE

MAX_LIN, MAX_ANG = MOBILE_BASE.max_lin, MOBILE_BASE.max_ang

# 301..5001 digits: past float's range and past Python's 4300-digit int() limit.
HUGE_INTEGERS = st.builds(str.__add__, st.sampled_from("123456789"), st.text("0123456789", min_size=300, max_size=5000))
# Number spellings a model might produce, valid JSON or not.
SPELLINGS = st.one_of(
    st.integers().map(str),
    HUGE_INTEGERS,
    HUGE_INTEGERS.map(lambda i: f"-{i}"),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),           # nan, inf, 1e+308, ...
    st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999", "-1e999", "1E400", "0x1A", "0b101", "0o17",
                     "1_000", "+1", ".5", "5.", "01", "1e", "--1", "\u0661\u0662", "\uff11", "true", "null",
                     '"0.1"', '"-2"', '"1e999"', '"nan"', '"0x10"', '" 0.2 "', '"\u0663"', "[0.1]", "{}"]),
    st.text(alphabet="0123456789.-+eE", min_size=1, max_size=40),
    st.floats(allow_nan=False, allow_infinity=False).map(lambda f: json.dumps(str(f))),
)


def _parse(raw: str) -> Action | None:
    try:
        return vlm.parse_action(raw, MAX_LIN, MAX_ANG)
    except ModelOutputError as err:
        assert err.raw == raw
        return None


@settings(max_examples=400, deadline=None)
@given(lin=SPELLINGS, ang=SPELLINGS, prefix=st.sampled_from(["", "Sure: ", "```json\n", '{"x": ']))
def test_any_number_spelling_is_a_finite_clamped_action_or_a_model_output_error(lin, ang, prefix):
    action = _parse(f'{prefix}{{"linear_x": {lin}, "angular_z": {ang}}}')
    if action is not None:
        assert math.isfinite(action.linear_x) and math.isfinite(action.angular_z)
        assert abs(action.linear_x) <= MAX_LIN and abs(action.angular_z) <= MAX_ANG


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=300))
def test_any_text_is_an_action_or_a_model_output_error(text):
    action = _parse(text)
    if action is not None:
        assert abs(action.linear_x) <= MAX_LIN and abs(action.angular_z) <= MAX_ANG


@settings(max_examples=200, deadline=None)
@given(lin=st.floats(allow_nan=False, allow_infinity=False), ang=st.floats(allow_nan=False, allow_infinity=False))
def test_finite_numbers_are_clamped_not_refused(lin, ang):
    action = vlm.parse_action(json.dumps({"linear_x": lin, "angular_z": ang}), MAX_LIN, MAX_ANG)
    assert action == Action(max(-MAX_LIN, min(MAX_LIN, lin)), max(-MAX_ANG, min(MAX_ANG, ang)))


@pytest.mark.parametrize("number", ["9" * 310, "-" + "9" * 310, "9" * 4301, "1e999", "NaN", "Infinity", "0x1A"])
def test_numbers_python_cannot_hold_are_model_output_errors(number):
    # 310 digits: float(int) raised OverflowError; 4301 digits: int() raised ValueError (before: a generic 502).
    with pytest.raises(ModelOutputError) as err:
        vlm.parse_action(f'{{"linear_x": {number}, "angular_z": 0}}', MAX_LIN, MAX_ANG)
    assert err.value.raw.startswith('{"linear_x"')


def test_strings_holding_plain_numbers_are_numbers():
    assert vlm.parse_action('{"linear_x": "0.1", "angular_z": "-5"}', MAX_LIN, MAX_ANG) == Action(0.1, -MAX_ANG)
    for bad in ('"nan"', '"1e999"', '"0x10"', '"\u0663"', '"1_0"'):
        with pytest.raises(ModelOutputError):
            vlm.parse_action(f'{{"linear_x": {bad}, "angular_z": 0}}', MAX_LIN, MAX_ANG)


def test_deep_nesting_and_huge_texts_are_model_output_errors():
    with pytest.raises(ModelOutputError):
        vlm.parse_action('{"linear_x": ' + "[" * 50_000, MAX_LIN, MAX_ANG)
    with pytest.raises(ModelOutputError):
        vlm.parse_action(" " * (vlm.MAX_RAW_CHARS + 1) + '{"linear_x": 0, "angular_z": 0}', MAX_LIN, MAX_ANG)


def test_default_clamp_is_the_robot_and_the_prompt_uses_its_limits():
    assert vlm.parse_action('{"linear_x": 9, "angular_z": -9}') == Action(MOBILE_BASE.max_lin, -MOBILE_BASE.max_ang)
    assert f"{MOBILE_BASE.max_lin:g}" in vlm.SYSTEM_PROMPT
    scan = vlm.scan_text({"scan": {"front_min_m": 1.0}})
    assert f"closer than {MOBILE_BASE.hard_avoid_m:g} m" in scan


def test_done_is_asked_for_in_the_prompt_and_schema_and_read_when_true_only():
    assert "done" in vlm.SYSTEM_PROMPT and vlm.ACTION_SCHEMA["properties"]["done"]["type"] == "boolean"
    assert vlm.parse_done('{"linear_x": 0, "angular_z": 0, "done": true}') == "the model said done"
    assert vlm.parse_done('{"action": {"linear_x": 0, "angular_z": 0, "done": true}}') == "the model said done"
    for raw in ('{"linear_x": 0, "angular_z": 0}', '{"linear_x": 0, "angular_z": 0, "done": false}',
                '{"linear_x": 0, "angular_z": 0, "done": "yes"}', "no json", '{"done": 1}'):
        assert vlm.parse_done(raw) is None
    # An answer without "done" is still an action (a model in prompt-only mode).
    assert vlm.parse_action('{"linear_x": 0.1, "angular_z": 0}').linear_x == 0.1
