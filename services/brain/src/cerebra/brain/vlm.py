"""What every vision-language backend shares: the prompt, the action schema and the strict parser."""

from __future__ import annotations

import json
import logging
import math
import re
from typing import Any

from cerebra.brain.policy import Action, ModelOutputError
from cerebra.common.robot import MOBILE_BASE

ACTION_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "linear_x": {"type": "number", "description": "forward speed, m/s (negative = backwards)"},
        "angular_z": {"type": "number", "description": "yaw rate, rad/s (positive = turn left)"},
        "done": {"type": "boolean", "description": "true once the instruction is carried out (e.g. stopped at the "
                                                   "target); the robot then stops"},
    },
    # Every property required: OpenAI's strict json_schema mode asks for it. The parser still takes an
    # answer without "done" (a model answering in prompt-only mode): not done.
    "required": ["linear_x", "angular_z", "done"],
    "additionalProperties": False,
}

SYSTEM_PROMPT = (
    "You drive a small differential-drive robot from its front camera image. "
    "Answer with exactly one JSON object and nothing else: "
    '{"linear_x": <forward speed in m/s>, "angular_z": <turn rate in rad/s, positive turns left>, '
    '"done": <true once the instruction is carried out, else false>}. '
    f"Typical values: linear_x between -0.2 and {MOBILE_BASE.max_lin:g}, angular_z between -1.0 and 1.0. Rules: "
    "if a white cylinder is visible, turn toward it (angular_z toward the side it is on) and drive to it, "
    "slowing down as it gets bigger, and stop (0, 0) when it fills the lower centre of the image; "
    "if a wall or obstacle touches the bottom edge of the image, do not drive into it: turn away; "
    "if nothing useful is visible, explore by turning slowly in place; "
    "if the instruction says stop or halt, answer {\"linear_x\": 0, \"angular_z\": 0, \"done\": true}; "
    "say done true only when the instruction is carried out (e.g. you stopped at the white cylinder, it fills "
    "the lower centre of the image): the task then ends and the robot stops."
)

_SCAN_KEYS = ("front_min_m", "left_min_m", "right_min_m", "global_min_m", "obstacle_front", "ranges_valid_ratio",
              "scan_age_s", "ok", "reason")

log = logging.getLogger("cerebra.brain.vlm")
LOGGED_RAW_CHARS = 2000
# Longest model text the parser looks at: a real answer is a few dozen characters.
MAX_RAW_CHARS = 65_536
# A JSON number written as a string ("0.2"): ASCII digits only (float() would also take "nan", "1_0", "٣").
_NUMBER_STRING = re.compile(r"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?")


def scan_text(sensor_context: dict[str, Any] | None) -> str:
    """One line describing the lidar summary for the prompt ('' when none was sent)."""
    if not isinstance(sensor_context, dict):
        return ""
    scan = sensor_context.get("scan")
    if not isinstance(scan, dict):
        return ""
    parts = []
    for key in _SCAN_KEYS:
        if key in scan:
            v = scan[key]
            parts.append(f"{key}={v:.2f}" if isinstance(v, float) and math.isfinite(v) else f"{key}={v}")
    if not parts:
        return ""
    return ("Lidar summary (distances in metres; front = +-15 deg, left/right = +-20 deg around +-90 deg): "
            + ", ".join(parts) + f". Obstacles closer than {MOBILE_BASE.hard_avoid_m:g} m in front must not be "
            "driven into.")


def user_prompt(instruction: str, sensor_context: dict[str, Any] | None, images_note: str = "") -> str:
    """The user turn's text; `images_note` says what the images are when there is more than one."""
    text = f"Instruction: {instruction.strip()}"
    scan = scan_text(sensor_context)
    if scan:
        text += "\n" + scan
    if images_note:
        text += "\n" + images_note
    return text + "\nReply with the JSON object only."


def _as_float(text: str) -> float:
    """JSON numbers of any size become floats (huge ones inf, caught later), never Python ints:
    int() of a 4301-digit literal raises ValueError and float(huge int) OverflowError."""
    return float(text)


_DECODER = json.JSONDecoder(parse_int=_as_float, parse_float=_as_float, parse_constant=_as_float)


def _number(obj: dict[str, Any], key: str, raw: str) -> float:
    v = obj.get(key)
    if isinstance(v, str) and _NUMBER_STRING.fullmatch(v.strip()):
        v = float(v.strip())
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ModelOutputError(f"model output has no finite number for {key!r}", raw)
    return float(v)


def _first_object(raw: str) -> dict[str, Any] | None:
    start = raw.find("{")
    while start != -1:
        try:
            obj, _ = _DECODER.raw_decode(raw, start)
        except (ValueError, RecursionError):   # JSONDecodeError is a ValueError; deep nesting recurses
            obj = None
        if isinstance(obj, dict):
            return obj
        start = raw.find("{", start + 1)
    return None


def parse_action(raw: str, max_lin: float = MOBILE_BASE.max_lin, max_ang: float = MOBILE_BASE.max_ang) -> Action:
    """The first JSON object in the text, validated and clamped to +-max_lin/+-max_ang (the brain range;
    the robot's own limits by default); ModelOutputError for anything else."""
    if len(raw) > MAX_RAW_CHARS:
        raise ModelOutputError(f"model output is longer than {MAX_RAW_CHARS} characters", raw)
    obj = _first_object(raw)
    if obj is None:
        raise ModelOutputError("model output contains no JSON object", raw)
    # {"action": {...}} is a common wrapping; accept it, nothing looser.
    if "linear_x" not in obj and isinstance(obj.get("action"), dict):
        obj = obj["action"]
    return Action(_number(obj, "linear_x", raw), _number(obj, "angular_z", raw)).clamped(max_lin, max_ang)


def parse_done(raw: str) -> str | None:
    """The task contract's done reason from a model answer: `"done": true` in its first JSON object (or
    in its `action` wrapping) -> a reason naming the model's word; anything else (absent, false, not a
    boolean) -> None, never an error (the action is parsed on its own)."""
    if len(raw) > MAX_RAW_CHARS:
        return None
    obj = _first_object(raw)
    if obj is None:
        return None
    inner = obj.get("action")
    done = obj.get("done", inner.get("done") if isinstance(inner, dict) else None)
    return "the model said done" if done is True else None


def parse_logged(who: str, raw: str, max_lin: float = MOBILE_BASE.max_lin,
                 max_ang: float = MOBILE_BASE.max_ang) -> Action:
    """parse_action for a backend: a text that is not an action goes to the log, and the caller gets
    a ModelOutputError (502, counted as a parse failure) without it."""
    try:
        return parse_action(raw, max_lin, max_ang)
    except ModelOutputError as err:
        log.warning("%s: %s; raw text: %r", who, err.detail, raw[:LOGGED_RAW_CHARS])
        raise ModelOutputError(f"{who}: {err.detail} (raw text in the brain's log)", "") from None
