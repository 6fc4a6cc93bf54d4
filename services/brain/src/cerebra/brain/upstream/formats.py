"""Structured-output modes of the common model servers, how each is asked for, and what a refusal looks like.

OpenAI-compatible servers (`cloud` backend), probed in this order (docs/CONTRACTS.md, "Brain VLM upstreams"):
1. `json_schema`: response_format {"type": "json_schema", "json_schema": {"name", "strict", "schema"}}
   (OpenAI, vLLM, SGLang, LM Studio, Ollama's /v1, recent llama.cpp);
2. `json_object_schema`: response_format {"type": "json_object", "schema": ...}, llama.cpp's
   grammar-enforced dialect (llama-server, llama-cpp-python);
3. `json_object`: JSON mode without a schema (OpenAI, vLLM, llama.cpp, Ollama's /v1; LM Studio refuses it);
4. `none`: no constraint; the prompt asks for JSON and the strict parser checks it.
`guided_json` (vLLM's extra field) and `grammar` (llama.cpp's GBNF field) are used only when
forced: a server that does not know a top-level field ignores it, so a probe cannot tell.
Ollama's native /api/chat: `schema` (format = the JSON schema), `json` (format = "json"), `none`.
"""

from __future__ import annotations

from typing import Any

CLOUD_ORDER: tuple[str, ...] = ("json_schema", "json_object_schema", "json_object", "none")
CLOUD_MODES: tuple[str, ...] = (*CLOUD_ORDER, "guided_json", "grammar")
OLLAMA_ORDER: tuple[str, ...] = ("schema", "json", "none")

# GBNF (llama.cpp grammar) of one action object: two plain decimal numbers, nothing else.
ACTION_GBNF = r"""root ::= "{" ws "\"linear_x\"" ws ":" ws num ws "," ws "\"angular_z\"" ws ":" ws num ws "}"
num ::= "-"? int frac?
int ::= "0" | [1-9] [0-9]? [0-9]?
frac ::= "." [0-9] [0-9]? [0-9]? [0-9]?
ws ::= " "?
"""

# Words a 500 body uses when it is about the output format (llama.cpp: 'response_format type must be
# one of "text" or "json_object", but got: json_schema').
_FORMAT_WORDS = ("response_format", "json_schema", "json_object", "schema", "grammar", "guided", "format")


def apply_cloud_mode(body: dict[str, Any], mode: str, schema: dict[str, Any]) -> dict[str, Any]:
    """The chat-completions body asking for `mode` (a copy; the input is left as it is)."""
    out = dict(body)
    if mode == "json_schema":
        out["response_format"] = {"type": "json_schema",
                                  "json_schema": {"name": "twist", "strict": True, "schema": schema}}
    elif mode == "json_object_schema":
        out["response_format"] = {"type": "json_object", "schema": schema}
    elif mode == "json_object":
        out["response_format"] = {"type": "json_object"}
    elif mode == "guided_json":
        out["guided_json"] = schema
    elif mode == "grammar":
        out["grammar"] = ACTION_GBNF
    return out


def apply_ollama_mode(body: dict[str, Any], mode: str, schema: dict[str, Any]) -> dict[str, Any]:
    out = dict(body)
    if mode == "schema":
        out["format"] = schema
    elif mode == "json":
        out["format"] = "json"
    return out


def may_be_refusal(status: int, text: str) -> bool:
    """An answer that may refuse the requested format: 400, 422, or a 500 whose body names the format.
    (Confirmed by probing: a 400 about something else leaves the mode as it is.)"""
    if status in (400, 422):
        return True
    return status == 500 and any(word in text.lower() for word in _FORMAT_WORDS)

