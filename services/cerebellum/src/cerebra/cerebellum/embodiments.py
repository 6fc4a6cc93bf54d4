"""The robots the cerebellum drives, one registration line each, keyed by the sim's RobotSpec kind
(docs/CONTRACTS.md, "Adding a robot"). Nothing else in the cerebellum asks which robot it drives."""

from __future__ import annotations

from .armloop import PANDA
from .embodiment import CerebellumEmbodiment
from .loop import MOBILE

EMBODIMENTS: tuple[CerebellumEmbodiment, ...] = (MOBILE, PANDA)


def for_kind(kind: str) -> CerebellumEmbodiment:
    """The embodiment of a RobotSpec kind; ValueError naming the kinds this cerebellum drives."""
    for e in EMBODIMENTS:
        if e.kind == kind:
            return e
    raise ValueError(f"no embodiment for a robot of kind {kind!r}; this cerebellum drives "
                     f"{', '.join(e.kind for e in EMBODIMENTS)}")
