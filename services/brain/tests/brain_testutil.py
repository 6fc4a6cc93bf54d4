"""Helpers for the brain tests: real `cerebra-brain` processes on ephemeral loopback ports, test images."""

from __future__ import annotations

import base64
import os
import selectors
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import cv2
import httpx
import numpy as np

BRAIN = os.path.join(os.path.dirname(sys.executable), "cerebra-brain")
FRAMES = Path(__file__).parent / "data"


@dataclass
class Brain:
    url: str
    proc: subprocess.Popen
    client: httpx.Client
    errlog: IO[str]

    def act(self, instruction: str = "go to the white cylinder", image: np.ndarray | None = None,
            **extra: object) -> httpx.Response:
        body: dict[str, object] = {"instruction": instruction, "image_b64": jpeg_b64(image if image is not None
                                                                                     else scene())}
        body.update(extra)
        return self.client.post("/act", json=body)


def start_brain(*args: str, env: dict[str, str] | None = None, ready_timeout_s: float = 60.0) -> Brain:
    """Start cerebra-brain on port 0, read the bound port from its stdout, wait for /health 200."""
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    errlog = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen([BRAIN, "--host", "127.0.0.1", "--port", "0", *args], env=full_env,
                            stdout=subprocess.PIPE, stderr=errlog, text=True)
    assert proc.stdout is not None

    def fail(why: str) -> RuntimeError:
        proc.kill()
        proc.wait(5)
        errlog.seek(0)
        return RuntimeError(f"cerebra-brain {why}: {errlog.read()[-3000:]}")

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + ready_timeout_s
    while True:
        if time.monotonic() > deadline:
            raise fail("did not start")
        if not sel.select(timeout=0.5):
            continue
        line = proc.stdout.readline()
        if not line:
            raise fail("exited before listening")
        if "listening on" in line:
            break
    url = line.strip().rsplit(" ", 1)[1]
    client = httpx.Client(base_url=url, timeout=60.0)
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if client.get("/health").status_code == 200:
                return Brain(url, proc, client, errlog)
        except httpx.TransportError:
            pass
        time.sleep(0.05)
    raise fail("not ready")


def stop_brain(b: Brain) -> None:
    b.client.close()
    b.errlog.close()
    b.proc.terminate()
    try:
        b.proc.wait(10)
    except subprocess.TimeoutExpired:
        b.proc.kill()
        b.proc.wait(5)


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
