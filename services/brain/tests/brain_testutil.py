"""Helpers for the brain tests: real `cerebra-brain` processes (cerebra.testsupport.brain), test images."""

from __future__ import annotations

import base64
from pathlib import Path

import cv2
import httpx
import numpy as np

from cerebra.common.procs import console_script
from cerebra.testsupport.brain import Brain as _Brain
from cerebra.testsupport.brain import start_brain as _start_brain
from cerebra.testsupport.brain import stop_brain

__all__ = ["BRAIN", "Brain", "jpeg_b64", "scene", "sim_frame", "start_brain", "stop_brain"]
BRAIN = console_script("cerebra-brain")
FRAMES = Path(__file__).parent / "data"


class Brain(_Brain):
    """A started brain plus a /act shortcut with a synthetic scene."""

    def act(self, instruction: str = "go to the white cylinder", image: np.ndarray | None = None,
            **extra: object) -> httpx.Response:
        body: dict[str, object] = {"instruction": instruction, "image_b64": jpeg_b64(image if image is not None
                                                                                     else scene())}
        body.update(extra)
        return self.client.post("/act", json=body)


def start_brain(*args: str, env: dict[str, str] | None = None, ready_timeout_s: float = 60.0,
                wait_ready: bool = True) -> Brain:
    """cerebra.testsupport.brain.start_brain, returning this module's Brain."""
    b = _start_brain(*args, env=env, ready_timeout_s=ready_timeout_s, wait_ready=wait_ready)
    return Brain(b.url, b.proc, b.client, b.errlog)


def jpeg_b64(img: np.ndarray, quality: int = 80) -> str:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return base64.b64encode(buf.tobytes()).decode()


def scene(cx: float = 160, width: float = 40, height: float = 90, bottom: int = 170,
          wall: tuple[int, int, int] = (150, 160, 170), size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """A synthetic 320x240 view: backdrop, a wall band, a grey floor and a shaded white cylinder."""
    w, h = size
    img = np.zeros((h, w, 3), np.uint8)
    horizon = int(h * 0.55)
    img[:horizon - 25] = (200, 175, 150)
    img[horizon - 25:horizon] = wall
    img[horizon:] = (95, 100, 105)
    if width > 0:
        xs = np.arange(w)
        t = (xs - cx) / (width / 2)
        inside = np.abs(t) <= 1
        shade = (175 + 80 * np.sqrt(np.clip(1 - t * t, 0, 1))).astype(np.uint8)
        top = max(0, int(bottom - height))
        for x in np.nonzero(inside)[0]:
            img[top:bottom, x] = shade[x]
    return img


def sim_frame(name: str) -> np.ndarray:
    img = cv2.imread(str(FRAMES / name), cv2.IMREAD_COLOR)
    assert img is not None, name
    return img
