"""Request and response bodies of the gateway's HTTP API, and the instruction text rule."""

from __future__ import annotations

import unicodedata
from typing import Any

from pydantic import BaseModel, Field, field_validator

# The text rule itself is cerebra.common.text's (the cerebellum applies the same one over gRPC).
from cerebra.common.text import (
    BIDI_CONTROLS,
    ID_PATTERN,
    ID_RE,
    MAX_TEXT,
    REJECTED_CATEGORIES,
    check_text,
)

MAX_TIME_LIMIT_S = 86400.0
TASK_STATES = ("accepted", "running", "succeeded", "failed", "cancelled", "interrupted")


def _char_ranges(chars: set[str]) -> str:
    """A regex character-class body (\\uXXXX escapes, valid in Python and ECMA-262) of `chars`."""
    codes, out = sorted(map(ord, chars)), []
    i = 0
    while i < len(codes):
        j = i
        while j + 1 < len(codes) and codes[j + 1] == codes[j] + 1:
            j += 1
        out.append(f"\\u{codes[i]:04x}" + (f"-\\u{codes[j]:04x}" if j > i else ""))
        i = j + 1
    return "".join(out)


def _rejected_chars() -> set[str]:
    bmp = (chr(c) for c in range(0x10000))
    return {c for c in bmp if unicodedata.category(c) in REJECTED_CATEGORIES} | BIDI_CONTROLS


_WS = _char_ranges({chr(c) for c in range(0x10000) if chr(c).isspace()})  # what str.strip() removes
# Surrogates stay out of the pattern: schema validators built on Rust's regex (and UTF-8 itself) cannot
# express them; they only arrive as JSON "\\ud800" escapes, and the validator refuses them.
_BAD = _char_ranges({c for c in _rejected_chars() if unicodedata.category(c) != "Cs"})
# The whole rule as a JSON-schema pattern: optional whitespace, 1-MAX_TEXT characters that start and
# end with non-whitespace and contain no rejected character, optional whitespace.
TEXT_PATTERN = f"^[{_WS}]*[^{_WS}{_BAD}](?:[^{_BAD}]{{0,{MAX_TEXT - 2}}}[^{_WS}{_BAD}])?[{_WS}]*$"




class InstructionIn(BaseModel):
    text: str = Field(description=f"what the robot should do; trimmed, then 1-{MAX_TEXT} characters of one "
                                  "line of plain text: no control characters (Cc), unpaired surrogates (Cs), "
                                  "line/paragraph separators (Zl, Zp) or bidirectional-text controls "
                                  "(U+061C, U+200E/F, U+202A-U+202E, U+2066-U+2069)",
                      json_schema_extra={"minLength": 1, "pattern": TEXT_PATTERN},
                      examples=["go to the white cylinder"])
    id: str | None = Field(default=None, description="optional caller-chosen id (letters, digits, _ . : -); "
                                              "generated when absent",
                           json_schema_extra={"pattern": ID_PATTERN})

    time_limit_s: float | None = Field(default=None, ge=0, le=MAX_TIME_LIMIT_S, allow_inf_nan=False, strict=True,
                                       description="the task's time limit, seconds of the robot's loop clock; "
                                                   "absent or 0 = the cerebellum's default (--task-time-limit-s)")

    @field_validator("text")
    @classmethod
    def _check_text(cls, v: str) -> str:
        return check_text(v)

    @field_validator("id")
    @classmethod
    def _check_id(cls, v: str | None) -> str | None:
        if v is not None and not ID_RE.match(v):
            raise ValueError("id must be 1-64 letters, digits or _ . : -")
        return v


class TaskFeedbackOut(BaseModel):
    source: str = Field(description="decision source of the latest tick (brain, fallback, hard_avoid, ...)")
    distance_m: float = Field(description="path length driven by odometry since the task started (mobile base)")
    brain_progress: str | None = Field(description="the brain's own progress text, if it gives any")
    ticks: int = Field(description="control ticks spent on the task")


class TaskOut(BaseModel):
    """An instruction's lifecycle (docs/CONTRACTS.md, tasks)."""

    id: str
    text: str
    state: str = Field(description="accepted -> running -> succeeded | failed | cancelled | interrupted",
                       json_schema_extra={"enum": list(TASK_STATES)})
    active: bool = Field(description="accepted or running")
    reason: str | None = Field(description="why it ended: the brain's done reason, 'time limit', "
                                           "'superseded by <id>', 'stopped', ...")
    done_by: str | None = Field(description="who ended it: brain | embodiment | time_limit | user | restart")
    accepted_at: float | None = Field(description="unix time, seconds")
    started_at: float | None = Field(description="unix time of its first control tick")
    ended_at: float | None = Field(description="unix time")
    elapsed_s: float = Field(description="loop-clock seconds it has run (sim time in lockstep)")
    time_limit_s: float | None = Field(description="null = none")
    feedback: TaskFeedbackOut
    robot: str


class TaskListOut(BaseModel):
    tasks: list[TaskOut] = Field(description="newest first, the current one included")
    robot: str


class InstructionAccepted(BaseModel):
    id: str
    text: str
    accepted_at: float = Field(description="unix time, seconds")
    robot: str
    task: TaskOut | None = Field(default=None, description="the task it started (its URL is the Location header)")


class Stopped(BaseModel):
    stopped: bool = True
    robot: str
    at: float = Field(description="unix time, seconds")


class BrainDebugOut(BaseModel):
    """GET /brain/debug: the latest `debug` object of a successful brain answer (docs/CONTRACTS.md)."""

    debug: dict[str, Any] | None = Field(description=(
        "the brain's debug object, or null when there is none yet this episode (or it was not a JSON object "
        "within the 64 kB cap). A mapping brain sends {map: {origin_x, origin_y, resolution, width, height, "
        "png_b64}, path: [[x, y], ...], target: [x, y] | null, pose: [x, y, yaw], mode}; the map PNG is 8-bit "
        "grayscale, row 0 at the lowest y, 0 occupied, 255 free, 128 unknown; coordinates in the odometry frame"),
        examples=[{"map": {"origin_x": -2.0, "origin_y": -2.0, "resolution": 0.05, "width": 80, "height": 80,
                           "png_b64": "iVBORw0KGgo..."},
                   "path": [[0.0, 0.0], [0.5, 0.2]], "target": [0.5, 0.2], "pose": [0.0, 0.0, 0.0],
                   "mode": "explore"}])
    episode_id: str = Field(description="episode of the observation the answer was built from (the current one "
                                        "when there is none)")
    sim_time: float = Field(description="sim time of that observation, seconds")
    robot: str


def validation_message(errors: list[dict[str, Any]]) -> str:
    """One readable line from pydantic's error list ("text: text is empty ...; id: ...")."""
    parts = []
    for e in errors:
        loc = ".".join(str(p) for p in e.get("loc", ()) if p != "body") or "body"
        msg = str(e.get("msg", "invalid")).removeprefix("Value error, ")
        if e.get("type") == "json_invalid":
            loc, msg = "body", "is not valid JSON; send {\"text\": \"...\"}"
        elif e.get("type") == "missing" and loc == "body":
            msg = "is missing; send {\"text\": \"...\"}"
        elif e.get("type") == "model_attributes_type" and loc == "body":
            msg = "must be a JSON object like {\"text\": \"...\"} (Content-Type: application/json)"
        parts.append(f"{loc}: {msg}")
    return "; ".join(parts)
