"""OpenAI-compatible Chat Completions backend (OpenAI, vLLM, SGLang, ...).

The image goes as a data URL; the answer is constrained with `response_format`
json_schema where the server supports it. In `auto` mode a server that refuses
response_format (HTTP 400/422 naming it) is asked again without it, and from then
on plain text + the strict parser is used. The API key is never logged or echoed.
"""

from __future__ import annotations

import logging
from typing import Any

import httpx

from cerebra.brain import imaging, vlm
from cerebra.brain.backends._http import model_text_error, post_json, upstream_status_error
from cerebra.brain.policy import ConfigError, Inference, Observation
from cerebra.brain.settings import BrainSettings

log = logging.getLogger("cerebra.brain.cloud")


class CloudPolicy:
    backend = "cloud"
    device = "remote"
    decode_width = 1
    concurrent = False
    stateless = False

    def __init__(self, settings: BrainSettings) -> None:
        if not settings.cloud_base_url:
            raise ConfigError("CLOUD_BASE_URL (--cloud-base-url) is required for VLA_BACKEND=cloud, "
                              "e.g. https://api.openai.com/v1 or http://vllm:8000/v1")
        if not settings.cloud_model:
            raise ConfigError("CLOUD_MODEL (--cloud-model) is required for VLA_BACKEND=cloud")
        self.base_url = settings.cloud_base_url
        self.model_name = settings.cloud_model
        self.model = f"cloud:{self.model_name}"
        self._key = settings.cloud_api_key
        self.max_tokens, self.temperature = settings.cloud_max_tokens, settings.cloud_temperature
        self.use_schema = settings.cloud_response_format != "none"
        self.auto = settings.cloud_response_format == "auto"
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.client = httpx.Client(timeout=httpx.Timeout(settings.cloud_timeout_s, connect=5.0), trust_env=False)

    def load(self) -> None:
        pass

    def reset(self) -> None:
        pass

    def health(self) -> dict[str, Any]:
        return {"upstream": self.base_url, "response_format": "json_schema" if self.use_schema else "text",
                "api_key_set": bool(self._key)}

    def request_body(self, obs: Observation, schema: bool) -> dict[str, Any]:
        fmt, _, _ = imaging.image_size(obs.jpeg)
        b64 = obs.image_b64.partition(",")[2] if obs.image_b64.startswith("data:") else obs.image_b64
        body: dict[str, Any] = {
            "model": self.model_name,
            "messages": [
                {"role": "system", "content": vlm.SYSTEM_PROMPT},
                {"role": "user", "content": [
                    {"type": "text", "text": vlm.user_prompt(obs.instruction, obs.sensor_context)},
                    {"type": "image_url", "image_url": {"url": f"data:image/{fmt};base64,{b64}"}},
                ]},
            ],
            "max_tokens": self.max_tokens,
            "temperature": self.temperature,
        }
        if schema:
            body["response_format"] = {"type": "json_schema", "json_schema": {
                "name": "twist", "strict": True, "schema": vlm.ACTION_SCHEMA}}
        return body

    def infer(self, obs: Observation) -> Inference:
        headers = {"Authorization": f"Bearer {self._key}"} if self._key else {}
        url = f"{self.base_url}/chat/completions"
        status, data, text = post_json(self.client, url, self.request_body(obs, self.use_schema), "cloud",
                                       self._key, headers)
        if status in (400, 422) and self.use_schema and self.auto and "response_format" in text:
            log.warning("cloud server refused response_format json_schema; using plain text from now on")
            self.use_schema = False
            status, data, text = post_json(self.client, url, self.request_body(obs, False), "cloud", self._key,
                                           headers)
        if status != 200:
            raise upstream_status_error("cloud", status, data, text, self._key)
        raw = _message_text(data)
        if raw is None:
            raise model_text_error("cloud", text[:2000])
        return Inference([vlm.parse_action(raw, self.max_lin, self.max_ang)], raw=raw)


def _message_text(data: Any) -> str | None:
    try:
        msg = data["choices"][0]["message"]
    except (KeyError, IndexError, TypeError):
        return None
    content = msg.get("content") if isinstance(msg, dict) else None
    if isinstance(content, list):  # content parts
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    if not content and isinstance(msg, dict) and msg.get("refusal"):
        return str(msg["refusal"])
    return content if isinstance(content, str) else None
