"""OpenAI-compatible chat-completions stand-ins, one `dialect` per server family, answering as each
server's docs and issue tracker show (status code and body of a refused response_format):

- openai / vllm / sglang: json_schema and json_object accepted; vLLM's 400 for what it does not know;
- llamacpp: llama-server before json_schema support: HTTP 500 {"error": {"code": 500, "message":
  "response_format type must be one of \\"text\\" or \\"json_object\\", but got: json_schema",
  "type": "server_error"}}; json_object with a "schema" is grammar-enforced;
- llamacpp_python: llama-cpp-python's server: HTTP 500 for json_schema, the body carrying a
  Python traceback with file paths; json_object + schema accepted;
- lmstudio: json_schema only; json_object -> 400 {"error": "'response_format.type' must be
  'json_schema' or 'text'"};
- plain: any response_format -> 400 naming it.
`prompt_tokens` count the text (4 characters a token) plus 85 per image (the pixels decide, as for
a vision encoder), unless `text_only` (a server that silently drops images: the count does not
change) or `image_as_text` (a text-only chat template that pastes the data URL into the prompt).
`max_images`: more image parts than that get vLLM's answer when its `--limit-mm-per-prompt` is lower
(the default was 1 image): HTTP 400 "At most 1 image(s) may be provided in one request." (vllm#13513).
"""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import Any

from standins.server import Answer, StandInServer

VALID = '{"linear_x": 0.2, "angular_z": -0.3}'
LLAMACPP_500 = {"error": {"code": 500, "message": 'response_format type must be one of "text" or "json_object", '
                          "but got: json_schema", "type": "server_error"}}
TRACEBACK = ('Traceback (most recent call last):\n  File "/opt/venv/lib/python3.11/site-packages/llama_cpp/server/'
             'errors.py", line 173, in custom_route_handler\n    response = await original_route_handler(request)\n'
             "ValueError: response_format json_schema is not supported")
LLAMACPP_PY_500 = {"error": {"message": TRACEBACK, "type": "internal_server_error", "param": None, "code": None}}
LMSTUDIO_400 = {"error": "'response_format.type' must be 'json_schema' or 'text'"}


def vllm_too_many_images(limit: int) -> dict[str, Any]:
    return {"object": "error", "message": f"At most {limit} image(s) may be provided in one request.",
            "type": "BadRequestError", "param": None, "code": 400}


def vllm_400(message: str) -> dict[str, Any]:
    return {"error": {"message": message, "type": "BadRequestError", "param": None, "code": 400}}


ACCEPTS: dict[str, tuple[str, ...]] = {
    "openai": ("json_schema", "json_object"),
    "vllm": ("json_schema", "json_object"),
    "sglang": ("json_schema", "json_object"),
    "llamacpp": ("json_object",),
    "llamacpp_python": ("json_object",),
    "lmstudio": ("json_schema",),
    "plain": (),
}


def random_tiny_model(seed: int = 0, valid_share: float = 0.5) -> Callable[[dict[str, Any]], str]:
    """Answers like a random tiny model: a valid action (any size, clamped by the brain) or garbage."""
    rng = random.Random(seed)
    garbage = ["", "I cannot see the robot.", '{"linear_x": ', '{"linear_x": 1e999, "angular_z": 0}',
               '{"linear_x": ' + "9" * 400 + ', "angular_z": 1}', '{"linear_x": NaN, "angular_z": 0}',
               '{"linear_x": 0x1F, "angular_z": 0}', '{"speed": 1}', "[0.1, 0.2]", "{{{{"]

    def answer(_: dict[str, Any]) -> str:
        if rng.random() < valid_share:
            return f'{{"linear_x": {rng.uniform(-3, 3):.3f}, "angular_z": {rng.uniform(-5, 5):.3f}}}'
        return rng.choice(garbage)
    return answer


def _count_parts(body: dict[str, Any]) -> tuple[int, int, int]:
    """(characters of text, images, characters of image URLs) over the request's messages."""
    chars, images, url_chars = 0, 0, 0
    for msg in body.get("messages", []):
        content = msg.get("content")
        parts: list[dict[str, Any]] = content if isinstance(content, list) else [{"type": "text",
                                                                                     "text": str(content)}]
        for part in parts:
            if part.get("type") == "image_url":
                images += 1
                url_chars += len(part["image_url"]["url"])
            else:
                chars += len(part.get("text", ""))
    return chars, images, url_chars


class OpenAIStandIn(StandInServer):
    def __init__(self, dialect: str = "openai", text_only: bool = False,
                 reply: Callable[[dict[str, Any]], str] | None = None, model: str = "tiny-vlm",
                 port: int = 0, start: bool = True, reject_images: bool = False, usage: bool = True,
                 image_as_text: bool = False, max_images: int | None = None) -> None:
        self.dialect = dialect
        self.text_only = text_only
        self.reject_images = reject_images   # vLLM serving a text-only model: 400 for an image part
        self.usage = usage                   # False: no "usage" in answers
        self.image_as_text = image_as_text
        self.max_images = max_images
        self.reply = reply or (lambda _: VALID)
        self.model = model
        self.override: Answer | None = None   # answer every chat request with this (errors, crashes)
        super().__init__(port, start)

    def route(self, method: str, path: str, body: Any) -> Answer:
        if method == "GET" and path == "/v1/models":
            return Answer(200, {"object": "list", "data": [{"id": self.model, "object": "model"}]})
        if method != "POST" or path != "/v1/chat/completions":
            return Answer(404, {"error": {"message": f"not found: {path}"}})
        if self.override is not None:
            return self.override
        if self.max_images is not None and _count_parts(body)[1] > self.max_images:
            return Answer(400, vllm_too_many_images(self.max_images))
        if self.reject_images and _count_parts(body)[1]:
            return Answer(400, vllm_400("Qwen2ForCausalLM is not a multimodal model"))
        refusal = self.refusal(body)
        if refusal is not None:
            return refusal
        return Answer(200, self.completion(body, self.reply(body)))

    def refusal(self, body: dict[str, Any]) -> Answer | None:
        rf = body.get("response_format")
        if not isinstance(rf, dict) or rf.get("type") in (None, "text"):
            return None
        kind = rf["type"]
        if kind in ACCEPTS[self.dialect]:
            return None
        if self.dialect == "llamacpp":
            return Answer(500, LLAMACPP_500)
        if self.dialect == "llamacpp_python":
            return Answer(500, LLAMACPP_PY_500)
        if self.dialect == "lmstudio":
            return Answer(400, LMSTUDIO_400)
        return Answer(400, vllm_400(f"response_format type {kind!r} is not supported"))

    def prompt_tokens(self, body: dict[str, Any]) -> int:
        chars, images, url_chars = _count_parts(body)
        if self.image_as_text:
            return (chars + url_chars) // 4
        return chars // 4 + (0 if self.text_only else 85 * images)

    def completion(self, body: dict[str, Any], text: str) -> dict[str, Any]:
        prompt = self.prompt_tokens(body)
        out: dict[str, Any] = {"id": "chatcmpl-1", "object": "chat.completion", "created": 0, "model": body.get("model"),
                               "choices": [{"index": 0, "finish_reason": "stop",
                                            "message": {"role": "assistant", "content": text}}],
                               "usage": {"prompt_tokens": prompt, "completion_tokens": 8, "total_tokens": prompt + 8}}
        if not self.usage:
            del out["usage"]
        return out
