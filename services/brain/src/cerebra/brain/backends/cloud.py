"""OpenAI-compatible Chat Completions backend (OpenAI, vLLM, SGLang, llama.cpp, LM Studio, Ollama's /v1).

The image goes as a data URL (with VLM_MAP_IMAGE, the episode's map as a second, PNG, image_url part).
The answer is constrained with the best structured-output mode the
server accepts (cerebra.brain.upstream.formats: json_schema, llama.cpp's json_object + schema,
json_object, none), found by probing at start-up and again when a request is refused;
`CLOUD_RESPONSE_FORMAT` forces one. A background prober (GET /v1/models) keeps the readiness
honest. The API key is never logged or echoed.
"""

from __future__ import annotations

import logging
from typing import Any

import httpx

from cerebra.brain import imaging, vlm
from cerebra.brain.backends._http import Reply, post_json, request
from cerebra.brain.policy import BrainError, ConfigError, Inference, Observation, UpstreamTimeoutError
from cerebra.brain.settings import BrainSettings
from cerebra.brain.upstream import formats
from cerebra.brain.upstream.backend import UpstreamBackend
from cerebra.brain.upstream.imagecheck import ImageVerdict, tiny_jpeg_b64
from cerebra.brain.upstream.link import LinkConfig, Liveness, Verdict
from cerebra.brain.upstream.serving import generate, image_verdict, parse, probe_verdict, two_images_verdict
from cerebra.brain.upstream.settings import CloudChecks, load_checks

log = logging.getLogger("cerebra.brain.cloud")
PROBE_TEXT = 'Reply with {"linear_x": 0, "angular_z": 0}.'


def _forced_mode(value: str) -> str | None:
    if value == "auto":
        return None
    if value not in formats.CLOUD_MODES:
        raise ConfigError(f"CLOUD_RESPONSE_FORMAT {value!r}: use auto or one of {', '.join(formats.CLOUD_MODES)}")
    return value


class CloudPolicy(UpstreamBackend):
    backend = "cloud"

    def __init__(self, settings: BrainSettings) -> None:
        if not settings.cloud_base_url:
            raise ConfigError("CLOUD_BASE_URL (--cloud-base-url) is required for VLA_BACKEND=cloud, "
                              "e.g. https://api.openai.com/v1 or http://vllm:8000/v1")
        if not settings.cloud_model:
            raise ConfigError("CLOUD_MODEL (--cloud-model) is required for VLA_BACKEND=cloud")
        checks = load_checks(CloudChecks, "CLOUD_")
        self.use_map_image(settings.workers)
        self.base_url = settings.cloud_base_url
        self.model_name = settings.cloud_model
        self.model = f"cloud:{self.model_name}"
        self._key = settings.cloud_api_key
        self.max_tokens, self.temperature = settings.cloud_max_tokens, settings.cloud_temperature
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.connect(LinkConfig(
            "cloud", self.model_name, formats.CLOUD_ORDER, _forced_mode(settings.cloud_response_format),
            checks.image_check, "CLOUD_IMAGE_CHECK", self.episode_map is not None, checks.probe_interval_s,
            auth_hint="CLOUD_API_KEY (the server's --api-key)",
            route_hint=f"CLOUD_BASE_URL {self.base_url!r}: chat completions live at <base>/chat/completions, "
                       "so an OpenAI-compatible base usually ends in /v1"),
            settings.cloud_timeout_s, checks.probe_timeout_s)

    def health(self) -> dict[str, Any]:
        return {"upstream": self.base_url, "api_key_set": bool(self._key), **self.link.health(), **self.map_health()}

    # --- wire format ------------------------------------------------------------------------------
    @property
    def _headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self._key}"} if self._key else {}

    def _post(self, body: dict[str, Any], client: httpx.Client | None = None) -> Reply:
        return post_json(client or self.client, f"{self.base_url}/chat/completions", body, "cloud", self._key,
                         self._headers, retry_after_s=2 * self.link.cfg.interval_s)

    def request_body(self, obs: Observation, mode: str, map_b64: str | None = None) -> dict[str, Any]:
        """The chat-completions body: the text, the camera image, and the map image when there is one."""
        fmt, _, _ = imaging.image_size(obs.jpeg)
        b64 = obs.image_b64.partition(",")[2] if obs.image_b64.startswith("data:") else obs.image_b64
        parts: list[dict[str, Any]] = [
            {"type": "text", "text": self.user_text(obs, map_b64)},
            {"type": "image_url", "image_url": {"url": f"data:image/{fmt};base64,{b64}"}},
        ]
        if map_b64:
            parts.append({"type": "image_url", "image_url": {"url": f"data:image/png;base64,{map_b64}"}})
        body: dict[str, Any] = {
            "model": self.model_name,
            "messages": [
                {"role": "system", "content": vlm.SYSTEM_PROMPT},
                {"role": "user", "content": parts},
            ],
            "max_tokens": self.max_tokens,
            "temperature": self.temperature,
        }
        return formats.apply_cloud_mode(body, mode, vlm.ACTION_SCHEMA)

    def _probe_body(self, image: str | None, max_tokens: int, map_png: str | None = None) -> dict[str, Any]:
        parts: list[dict[str, Any]] = [{"type": "text", "text": PROBE_TEXT}]
        if image:
            parts.append({"type": "image_url", "image_url": {"url": "data:image/jpeg;base64," + image}})
        if map_png:
            parts.append({"type": "image_url", "image_url": {"url": "data:image/png;base64," + map_png}})
        return {"model": self.model_name, "messages": [{"role": "user", "content": parts}],
                "max_tokens": max_tokens, "temperature": 0}

    # --- hooks of the upstream link ---------------------------------------------------------------
    def alive(self) -> Liveness:
        try:
            reply = request(self.probe_client, "GET", f"{self.base_url}/models", "cloud", None, self._key,
                            self._headers)
        except UpstreamTimeoutError:
            return "timeout"
        except BrainError:
            return "down"
        return "up" if reply.status < 500 else "down"

    def try_mode(self, mode: str) -> Verdict:
        return probe_verdict(lambda: self._post(formats.apply_cloud_mode(self._probe_body(None, 8), mode,
                                                                         vlm.ACTION_SCHEMA)))

    def check_image(self) -> ImageVerdict:
        return image_verdict(lambda image: self._post(self._probe_body(image, 1)), "prompt_tokens", "usage",
                             "prompt_tokens")

    def try_two_images(self) -> Verdict:
        return two_images_verdict("cloud", lambda: self._post(self._probe_body(tiny_jpeg_b64(), 1,
                                                                                self.probe_map_png())))

    # --- serving ----------------------------------------------------------------------------------
    def infer(self, obs: Observation) -> Inference:
        map_b64 = self.map_image(obs)
        reply = generate(self.link, lambda mode: self._post(self.request_body(obs, mode, map_b64)))
        raw = _message_text(reply.data)
        return Inference([parse("cloud", raw, reply.text, self.max_lin, self.max_ang)], raw=raw or "",
                         done=vlm.parse_done(raw or ""))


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
