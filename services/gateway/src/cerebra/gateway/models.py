"""Request and response bodies of the gateway's HTTP API, and the instruction text rule."""

from __future__ import annotations

import re
import unicodedata
from typing import Any

from pydantic import BaseModel, Field, field_validator

MAX_TEXT = 500
ID_PATTERN = r"^[A-Za-z0-9_.:-]{1,64}$"
ID_RE = re.compile(ID_PATTERN)


class InstructionIn(BaseModel):
    text: str = Field(description=f"what the robot should do; trimmed, 1-{MAX_TEXT} characters, one line",
                      examples=["go to the white cylinder"])
    id: str | None = Field(None, description="optional caller-chosen id (letters, digits, _ . : -); "
                                              "generated when absent")

    @field_validator("text")
    @classmethod
    def _check_text(cls, v: str) -> str:
        v = v.strip()
        if not v:
            raise ValueError("text is empty (after trimming whitespace); say what the robot should do")
        if len(v) > MAX_TEXT:
            raise ValueError(f"text is {len(v)} characters long; at most {MAX_TEXT} are allowed")
        bad = next((c for c in v if unicodedata.category(c) == "Cc"), None)
        if bad is not None:
            raise ValueError(f"text contains a control character (U+{ord(bad):04X}); send one line of plain text")
        return v

    @field_validator("id")
    @classmethod
    def _check_id(cls, v: str | None) -> str | None:
        if v is not None and not ID_RE.match(v):
            raise ValueError("id must be 1-64 letters, digits or _ . : -")
        return v


class InstructionAccepted(BaseModel):
    id: str
    text: str
    accepted_at: float = Field(description="unix time, seconds")
    robot: str


class Stopped(BaseModel):
    stopped: bool = True
    robot: str
    at: float = Field(description="unix time, seconds")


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
