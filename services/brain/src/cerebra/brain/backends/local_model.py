"""Local Hugging Face vision-language model (Qwen-VL family, SmolVLM, any model with a chat template).

AutoProcessor + AutoModelForImageTextToText from LOCAL_MODEL_DIR, the image in
memory (PIL, no temp files), cuda -> mps -> cpu, fp16 on accelerators. One prompt
= one user turn with the image (with VLM_MAP_IMAGE, the episode's map as a second image), the
rules and the instruction (+ scan summary); the generated text goes through the strict JSON parser.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import cv2

from cerebra.brain import mapimage, vlm
from cerebra.brain.policy import ConfigError, Inference, Observation
from cerebra.brain.settings import BrainSettings

log = logging.getLogger("cerebra.brain.local_model")


class LocalModelPolicy:
    backend = "local-model"
    decode_width = 0   # full size: the processor resizes as the model wants
    concurrent = False
    stateless = False

    def __init__(self, settings: BrainSettings) -> None:
        raw = settings.local_model_dir.strip()
        if not raw:
            raise ConfigError("LOCAL_MODEL_DIR (--local-model-dir) is required for VLA_BACKEND=local-model")
        path = Path(raw).expanduser()
        if not path.is_dir():
            raise ConfigError(f"LOCAL_MODEL_DIR {raw!r}: no such folder")
        if not (path / "config.json").is_file():
            raise ConfigError(f"LOCAL_MODEL_DIR {raw!r}: not a Hugging Face model folder (no config.json)")
        if not any((path / f).is_file() for f in ("tokenizer.json", "tokenizer_config.json", "processor_config.json",
                                                  "preprocessor_config.json")):
            raise ConfigError(f"LOCAL_MODEL_DIR {raw!r}: no tokenizer/processor files next to the weights")
        self.path = path
        self.wanted_device = settings.local_device
        self.device: str = settings.local_device
        self.max_new_tokens = settings.local_max_new_tokens
        self.top_p, self.temperature = settings.local_top_p, settings.local_temperature
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.model = f"local:{path.name}"
        self.episode_map = mapimage.episode_map(settings.workers)

    def load(self) -> None:
        import torch
        from transformers import AutoModelForImageTextToText, AutoProcessor

        from cerebra.brain.backends._device import pick_device

        self.torch = torch
        self.device = pick_device(self.wanted_device)
        dtype = torch.float16 if self.device in ("cuda", "mps") else torch.float32
        self.processor = AutoProcessor.from_pretrained(self.path)
        template = getattr(self.processor, "chat_template", None) or getattr(
            getattr(self.processor, "tokenizer", None), "chat_template", None)
        if not template:
            raise ConfigError(f"LOCAL_MODEL_DIR {str(self.path)!r}: the model has no chat template")
        model: Any = AutoModelForImageTextToText.from_pretrained(self.path, dtype=dtype)  # .to() is mistyped
        self.llm = model.to(self.device).eval()
        tok = getattr(self.processor, "tokenizer", None)
        self.pad_id = getattr(tok, "pad_token_id", None) or getattr(tok, "eos_token_id", None)

    def reset(self) -> None:
        if self.episode_map is not None:
            self.episode_map.reset()

    def health(self) -> dict[str, Any]:
        # No constrained decoding here: the prompt asks for JSON and the strict parser checks it.
        return {"model_dir": str(self.path), "max_new_tokens": self.max_new_tokens, "response_format": "none",
                "map_image": self.episode_map.health() if self.episode_map is not None else False}

    def prompt(self, obs: Observation, with_map: bool = False) -> list[dict[str, Any]]:
        # One user turn: not every chat template accepts a system role (Idefics3/SmolVLM do not).
        note = mapimage.prompt_text(self.episode_map.view) if with_map and self.episode_map else ""
        text = vlm.SYSTEM_PROMPT + "\n\n" + vlm.user_prompt(obs.instruction, obs.sensor_context, note)
        images: list[dict[str, Any]] = [{"type": "image"}] * (2 if note else 1)
        return [{"role": "user", "content": [*images, {"type": "text", "text": text}]}]

    def model_inputs(self, obs: Observation) -> Any:
        """The processor's tensors for this request: the camera image, and the map image when the
        setting is on and the request has sensor_context version 2 (this folds its scan in)."""
        from PIL import Image

        assert obs.image_bgr is not None
        images = [Image.fromarray(cv2.cvtColor(obs.image_bgr, cv2.COLOR_BGR2RGB))]
        top_down = None if self.episode_map is None else self.episode_map.update(obs.instruction, obs.sensor_context)
        if top_down is not None:
            images.append(Image.fromarray(cv2.cvtColor(top_down, cv2.COLOR_BGR2RGB)))
        text = self.processor.apply_chat_template(self.prompt(obs, top_down is not None),
                                                  add_generation_prompt=True, tokenize=False)
        return self.processor(text=[text], images=images, return_tensors="pt").to(self.device)

    def infer(self, obs: Observation) -> Inference:
        inputs = self.model_inputs(obs)
        sample = self.temperature > 0
        gen: dict[str, Any] = {"max_new_tokens": self.max_new_tokens, "do_sample": sample, "pad_token_id": self.pad_id}
        if sample:
            gen.update(temperature=self.temperature, top_p=self.top_p)
        with self.torch.inference_mode():
            out = self.llm.generate(**inputs, **gen)
        new = out[:, inputs["input_ids"].shape[1]:]
        raw = self.processor.batch_decode(new, skip_special_tokens=True)[0].strip()
        return Inference([vlm.parse_logged("local-model", raw, self.max_lin, self.max_ang)], raw=raw,
                         done=vlm.parse_done(raw))
