"""Ollama backend: POST {OLLAMA_URL}/api/chat, image as base64, `format` = the action's JSON schema."""

from __future__ import annotations

from typing import Any

import httpx

from cerebra.brain import vlm
from cerebra.brain.backends._http import model_text_error, post_json, upstream_status_error
from cerebra.brain.policy import ConfigError, Inference, Observation
from cerebra.brain.settings import BrainSettings


class OllamaPolicy:
    backend = "ollama"
    device = "remote"
    decode_width = 1   # the JPEG goes upstream as is; a tiny decode only proves it is an image
    concurrent = False
    stateless = False

    def __init__(self, settings: BrainSettings) -> None:
        if not settings.ollama_url:
            raise ConfigError("OLLAMA_URL (--ollama-url) is required for VLA_BACKEND=ollama")
        if not settings.ollama_model:
            raise ConfigError("OLLAMA_MODEL (--ollama-model) is required for VLA_BACKEND=ollama")
        self.url = settings.ollama_url
        self.model_name = settings.ollama_model
        self.model = f"ollama:{self.model_name}"
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.client = httpx.Client(timeout=httpx.Timeout(settings.ollama_timeout_s, connect=5.0), trust_env=False)

    def load(self) -> None:
        pass

    def reset(self) -> None:
        pass

    def health(self) -> dict[str, Any]:
        return {"upstream": self.url}

    def request_body(self, obs: Observation) -> dict[str, Any]:
        image = obs.image_b64.partition(",")[2] if obs.image_b64.startswith("data:") else obs.image_b64
        return {
            "model": self.model_name,
            "stream": False,
            "format": vlm.ACTION_SCHEMA,
            "messages": [
                {"role": "system", "content": vlm.SYSTEM_PROMPT},
                {"role": "user", "content": vlm.user_prompt(obs.instruction, obs.sensor_context), "images": [image]},
            ],
            "options": {"temperature": 0.2},
        }

    def infer(self, obs: Observation) -> Inference:
        status, data, text = post_json(self.client, f"{self.url}/api/chat", self.request_body(obs), "ollama")
        if status != 200:
            raise upstream_status_error("ollama", status, data, text)
        msg = data.get("message") if isinstance(data, dict) else None
        raw = msg.get("content") if isinstance(msg, dict) else None
        if not isinstance(raw, str):
            raise model_text_error("ollama", text[:2000])
        return Inference([vlm.parse_action(raw, self.max_lin, self.max_ang)], raw=raw)
