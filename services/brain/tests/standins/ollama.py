"""An Ollama stand-in: /api/tags, /api/show (with or without "capabilities", as before Ollama 0.6),
/api/chat with `format` = a JSON schema, or, when `old`, only format "json" (a schema object then
fails Go's JSON decoding with HTTP 400, as Ollama before 0.5 answered). `single_image`: a model that takes
one image per message (llama3.2-vision; gemma3 in early 2025): HTTP 500 "vision model only supports a
single image per message" (ollama#9020, Ollama 0.5.7)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from standins.openai import VALID
from standins.server import Answer, StandInServer

SINGLE_IMAGE_500 = {"error": "vision model only supports a single image per message"}
OLD_FORMAT_400 = {"error": "json: cannot unmarshal object into Go struct field ChatRequest.format of type string"}


class OllamaStandIn(StandInServer):
    def __init__(self, model: str = "qwen2.5vl:3b", capabilities: list[str] | None = None, old: bool = False,
                 text_only: bool = False, reply: Callable[[dict[str, Any]], str] | None = None,
                 port: int = 0, start: bool = True, single_image: bool = False) -> None:
        self.model = model
        self.single_image = single_image
        self.capabilities = capabilities   # None: /api/show has no "capabilities" (older servers)
        self.old = old
        self.text_only = text_only
        self.reply = reply or (lambda _: VALID)
        self.override: Answer | None = None
        super().__init__(port, start)

    def route(self, method: str, path: str, body: Any) -> Answer:
        if method == "GET" and path == "/api/tags":
            return Answer(200, {"models": [{"name": self.model, "model": self.model}]})
        if method == "POST" and path == "/api/show":
            if body.get("model") != self.model:
                return Answer(404, {"error": f"model '{body.get('model')}' not found"})
            info: dict[str, Any] = {"details": {"family": "qwen25vl"}, "model_info": {}}
            if self.capabilities is not None:
                info["capabilities"] = self.capabilities
            return Answer(200, info)
        if method != "POST" or path != "/api/chat":
            return Answer(404, {"error": "404 page not found"})
        if self.override is not None:
            return self.override
        if self.old and isinstance(body.get("format"), dict):
            return Answer(400, OLD_FORMAT_400)
        if self.single_image and any(len(m.get("images") or []) > 1 for m in body["messages"]):
            return Answer(500, SINGLE_IMAGE_500)
        images = sum(len(m.get("images") or []) for m in body["messages"])
        chars = sum(len(m.get("content", "")) for m in body["messages"])
        return Answer(200, {"model": body["model"], "created_at": "2026-01-01T00:00:00Z",
                            "message": {"role": "assistant", "content": self.reply(body)}, "done": True,
                            "done_reason": "stop", "prompt_eval_count": chars // 4 + (0 if self.text_only else
                                                                                       64 * images),
                            "eval_count": 8})
