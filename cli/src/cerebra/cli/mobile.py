"""The mobile base as the CLI's embodiment: `cerebra eval`, `record` and `up` run it by eval.py,
record.py and up.py themselves."""

from __future__ import annotations

from cerebra.cli.embodiment import CliEmbodiment
from cerebra.common import brains
from cerebra.common.robot import MOBILE_BASE

SCENARIOS = ("stage1", "stage2", "stage3", "stage4")

MOBILE = CliEmbodiment(kind=MOBILE_BASE.kind, label="mobile base", scenarios=SCENARIOS,
                       backends=(*brains.BACKENDS, brains.NO_BRAIN), default_backend=brains.DEFAULT_BACKEND,
                       task="go to the white cylinder")
