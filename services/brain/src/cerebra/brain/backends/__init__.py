"""Backends, imported lazily by name so the rule brain never imports torch or transformers."""

from __future__ import annotations

import importlib

from cerebra.brain.policy import Policy
from cerebra.brain.settings import BrainSettings

_REGISTRY: dict[str, str] = {
    "rule": "cerebra.brain.backends.rule:RulePolicy",
    "adversarial": "cerebra.brain.backends.adversarial:AdversarialPolicy",
    "local-model": "cerebra.brain.backends.local_model:LocalModelPolicy",
    "ollama": "cerebra.brain.backends.ollama:OllamaPolicy",
    "cloud": "cerebra.brain.backends.cloud:CloudPolicy",
    "lerobot": "cerebra.brain.backends.lerobot:LeRobotPolicy",
    "nav": "cerebra.brain.backends.nav:NavPolicy",
}


def names() -> list[str]:
    return list(_REGISTRY)


def make_policy(settings: BrainSettings) -> Policy:
    """Construct (and validate, not yet load) the configured backend; ConfigError on bad settings."""
    module_name, _, cls_name = _REGISTRY[settings.backend].partition(":")
    cls = getattr(importlib.import_module(module_name), cls_name)
    return cls(settings)
