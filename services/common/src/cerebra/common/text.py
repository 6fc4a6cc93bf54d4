"""The one rule for text that people send the robot (instructions) and ids, applied at every entry
(the gateway's HTTP models, the cerebellum's gRPC SetInstruction), and `printable` for the way out:
text shown on a terminal (`cerebra status`) that came from elsewhere (alert labels, model names)."""

from __future__ import annotations

import re
import unicodedata

MAX_TEXT = 500
ID_PATTERN = r"^[A-Za-z0-9_.:-]{1,64}$"
ID_RE = re.compile(ID_PATTERN)
MAX_ID = 64

# Characters an instruction may not contain (after trimming): they break logs, prompts and one-line
# displays, or cannot be encoded at all. Unicode categories, plus the bidirectional-text controls.
REJECTED_CATEGORIES = {"Cc": "a control character", "Cs": "an unpaired surrogate (not encodable as UTF-8)",
                       "Zl": "a line separator", "Zp": "a paragraph separator"}
BIDI_CONTROLS = frozenset("\u061c\u200e\u200f" + "".join(map(chr, range(0x202A, 0x202F)))
                          + "".join(map(chr, range(0x2066, 0x206A))))


def text_problem(c: str) -> str | None:
    """What is wrong with character `c` in an instruction, or None when it is allowed."""
    if c in BIDI_CONTROLS:
        return "a bidirectional-text control"
    return REJECTED_CATEGORIES.get(unicodedata.category(c))


def check_text(v: str) -> str:
    """The trimmed instruction text; ValueError saying what is wrong with it."""
    v = v.strip()
    if not v:
        raise ValueError("text is empty (after trimming whitespace); say what the robot should do")
    if len(v) > MAX_TEXT:
        raise ValueError(f"text is {len(v)} characters long; at most {MAX_TEXT} are allowed")
    for c in v:
        problem = text_problem(c)
        if problem is not None:
            raise ValueError(f"text contains {problem} (U+{ord(c):04X}); send one line of plain text")
    return v


def check_id(v: str) -> str:
    """An instruction id as given ("" = none given); ValueError unless 1-64 letters, digits or _ . : -."""
    if v and not ID_RE.match(v):
        raise ValueError(f"id must be 1-{MAX_ID} letters, digits or _ . : - (got {len(v)} characters)")
    return v


def printable(v: object, limit: int = 200) -> str:
    """`v` as one line safe to print on a terminal: every character the instruction rule rejects (ESC
    and the other controls, bidi controls, separators) as a visible \\x/\\u escape, at most `limit`
    characters (then an ellipsis)."""
    text = str(v)
    cut = len(text) > limit
    out = "".join(c if text_problem(c) is None else (f"\\x{ord(c):02x}" if ord(c) < 0x100 else f"\\u{ord(c):04x}")
                  for c in text[:limit])
    return out + ("…" if cut else "")


def terminal_safe(v: object, limit: int = 500) -> object:
    """`v` (JSON-like: dicts, lists, strings, numbers) with every string, keys too, made `printable`."""
    if isinstance(v, str):
        return printable(v, limit)
    if isinstance(v, dict):
        return {printable(k, limit) if isinstance(k, str) else k: terminal_safe(x, limit) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [terminal_safe(x, limit) for x in v]
    return v
