"""Instruction keywords, matched as whole words ("bright" is not "right", "background" is not "back")."""

from __future__ import annotations

import re

from cerebra.brain.policy import Action

_WORDS = re.compile(r"[a-z]+")
STOP = {"stop", "halt", "freeze"}
BACK = {"back", "backward", "backwards", "reverse"}
LEFT = {"left"}
RIGHT = {"right"}
FORWARD = {"forward", "forwards", "ahead"}
# Words that name a visual target: with one of these the servo drives and left/right only pick the search side.
TARGET = {"cylinder", "target", "goal", "object", "pillar", "column", "post"}

TURN_ANG = 0.8
BACK_LIN = -0.15
FORWARD_LIN = 0.15


def words(text: str) -> set[str]:
    return set(_WORDS.findall(text.lower()))


def keyword_action(instruction: str) -> tuple[str, Action] | None:
    """(keyword, action) when the instruction is a direct motion command, else None (use the servo)."""
    w = words(instruction)
    if w & STOP:
        return "stop", Action(0.0, 0.0)
    if w & TARGET:
        return None
    if w & BACK:
        return "back", Action(BACK_LIN, 0.0)
    if w & LEFT and not w & RIGHT:
        return "left", Action(0.0, TURN_ANG)
    if w & RIGHT and not w & LEFT:
        return "right", Action(0.0, -TURN_ANG)
    if w & FORWARD:
        return "forward", Action(FORWARD_LIN, 0.0)
    return None


def search_side(instruction: str) -> float:
    """+1 (turn left, counter-clockwise) or -1 to search for a target; the instruction may hint a side."""
    w = words(instruction)
    return -1.0 if (w & RIGHT and not w & LEFT) else 1.0
