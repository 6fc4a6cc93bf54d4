"""Ollama backend: POST {OLLAMA_URL}/api/chat, image as base64, `format` = the action's JSON schema.

Older servers that refuse a schema in `format` get format "json", then none (probed at start-up
and again on a refusal; OLLAMA_RESPONSE_FORMAT forces one). A background prober (GET /api/tags)
keeps the readiness honest; /api/show's "capabilities" tells whether the model sees images.
With VLM_MAP_IMAGE the episode's map (a PNG) is the second entry of `images`.
"""

from __future__ import annotations

from typing import Any

from cerebra.brain import vlm
from cerebra.brain.backends._http import Reply, post_json, request
from cerebra.brain.policy import BrainError, ConfigError, Inference, Observation, UpstreamTimeoutError
from cerebra.brain.settings import BrainSettings
from cerebra.brain.upstream import formats
from cerebra.brain.upstream.backend import UpstreamBackend
from cerebra.brain.upstream.imagecheck import ImageVerdict, tiny_jpeg_b64
from cerebra.brain.upstream.link import LinkConfig, Liveness, Verdict
from cerebra.brain.upstream.serving import generate, image_verdict, parse, probe_verdict, two_images_verdict
from cerebra.brain.upstream.settings import OllamaChecks, load_checks

PROBE_TEXT = 'Reply with {"linear_x": 0, "angular_z": 0}.'


class OllamaPolicy(UpstreamBackend):
    backend = "ollama"

    def __init__(self, settings: BrainSettings) -> None:
        if not settings.ollama_url:
            raise ConfigError("OLLAMA_URL (--ollama-url) is required for VLA_BACKEND=ollama")
        if not settings.ollama_model:
            raise ConfigError("OLLAMA_MODEL (--ollama-model) is required for VLA_BACKEND=ollama")
        checks = load_checks(OllamaChecks, "OLLAMA_")
        self.use_map_image(settings.workers)
        self.url = settings.ollama_url
        self.model_name = settings.ollama_model
        self.model = f"ollama:{self.model_name}"
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        forced = None if checks.response_format == "auto" else checks.response_format
        self.connect(LinkConfig(
            "ollama", self.model_name, formats.OLLAMA_ORDER, forced, checks.image_check, "OLLAMA_IMAGE_CHECK",
            self.episode_map is not None, checks.probe_interval_s, route_hint=f"OLLAMA_URL {self.url!r}"), settings.ollama_timeout_s, checks.probe_timeout_s)

    def health(self) -> dict[str, Any]:
        return {"upstream": self.url, **self.link.health(), **self.map_health()}

    def _chat(self, body: dict[str, Any]) -> Reply:
        return post_json(self.client, f"{self.url}/api/chat", body, "ollama",
                         retry_after_s=2 * self.link.cfg.interval_s)

    def request_body(self, obs: Observation, mode: str = "schema", map_b64: str | None = None) -> dict[str, Any]:
        """The /api/chat body: the camera image in `images`, then the map image when there is one."""
        image = obs.image_b64.partition(",")[2] if obs.image_b64.startswith("data:") else obs.image_b64
        images = [image, map_b64] if map_b64 else [image]
        body = {
            "model": self.model_name,
            "stream": False,
            "messages": [
                {"role": "system", "content": vlm.SYSTEM_PROMPT},
                {"role": "user", "content": self.user_text(obs, map_b64), "images": images},
            ],
            "options": {"temperature": 0.2},
        }
        return formats.apply_ollama_mode(body, mode, vlm.ACTION_SCHEMA)

    def _probe_body(self, image: str | None, map_png: str | None = None) -> dict[str, Any]:
        user: dict[str, Any] = {"role": "user", "content": PROBE_TEXT}
        if image:
            user["images"] = [image, map_png] if map_png else [image]
        return {"model": self.model_name, "stream": False, "messages": [user],
                "options": {"temperature": 0, "num_predict": 1}}

    # --- hooks of the upstream link ---------------------------------------------------------------
    def alive(self) -> Liveness:
        try:
            reply = request(self.probe_client, "GET", f"{self.url}/api/tags", "ollama")
        except UpstreamTimeoutError:
            return "timeout"
        except BrainError:
            return "down"
        return "up" if reply.status < 500 else "down"

    def try_mode(self, mode: str) -> Verdict:
        return probe_verdict(lambda: self._chat(formats.apply_ollama_mode(self._probe_body(None), mode,
                                                                          vlm.ACTION_SCHEMA)))

    def check_image(self) -> ImageVerdict:
        """The model's capabilities (Ollama >= 0.6 lists "vision"), else the prompt_eval_count test."""
        try:
            show = post_json(self.probe_client, f"{self.url}/api/show", {"model": self.model_name}, "ollama")
        except BrainError as err:
            return ImageVerdict("unknown", err.detail)
        if show.status == 404:
            raise ConfigError(f"OLLAMA_MODEL {self.model_name!r} is not on the server {self.url} "
                              f"(ollama pull {self.model_name})")
        caps = show.data.get("capabilities") if isinstance(show.data, dict) else None
        if isinstance(caps, list):
            if "vision" in caps:
                return ImageVerdict("passed", "the model's capabilities include vision")
            return ImageVerdict("dropped", f"the model's capabilities are {caps}, without vision")
        return image_verdict(lambda image: self._chat(self._probe_body(image)), "prompt_eval_count",
                             "prompt_eval_count")

    def try_two_images(self) -> Verdict:
        return two_images_verdict("ollama", lambda: self._chat(self._probe_body(tiny_jpeg_b64(), self.probe_map_png())))

    # --- serving ----------------------------------------------------------------------------------
    def infer(self, obs: Observation) -> Inference:
        map_b64 = self.map_image(obs)
        reply = generate(self.link, lambda mode: self._chat(self.request_body(obs, mode, map_b64)))
        msg = reply.data.get("message") if isinstance(reply.data, dict) else None
        raw = msg.get("content") if isinstance(msg, dict) else None
        raw = raw if isinstance(raw, str) else None
        return Inference([parse("ollama", raw, reply.text, self.max_lin, self.max_ang)], raw=raw or "",
                         done=vlm.parse_done(raw or ""))
