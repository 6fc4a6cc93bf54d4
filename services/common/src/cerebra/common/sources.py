"""Names of the cerebellum's decision sources, derived from the proto enum (one definition).

The enum `cerebra.v1.DecisionSource` is the source of truth; its value names lower-cased
("HARD_AVOID" -> "hard_avoid") are what metrics labels, the gateway's JSON and eval reports use.
"""

from __future__ import annotations

from cerebra.v1 import cerebellum_pb2

_ENUM = cerebellum_pb2.DecisionSource

# In priority order (the enum's order): stop, hard_avoid, safety_slowdown, brain, fallback.
SOURCE_NAMES: tuple[str, ...] = tuple(
    n.lower() for n, v in sorted(_ENUM.items(), key=lambda kv: kv[1]) if v != 0)


def source_name(value: int) -> str:
    """Name of an enum value; "" for UNSPECIFIED or an unknown value."""
    if value == 0:
        return ""
    try:
        return str(_ENUM.Name(value)).lower()
    except ValueError:
        return ""


def source_value(name: str) -> int:
    """Enum value of a name (case-insensitive); ValueError for an unknown name."""
    return int(_ENUM.Value(name.upper()))
