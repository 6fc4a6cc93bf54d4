"""Offscreen camera renderer that keeps one GL context for the whole process.

mujoco.Renderer makes a new GL context per model (110-200 ms); a reset builds a
new model, so this keeps the context and only rebuilds the MjrContext. Every
call must come from the same thread (the engine's render thread).
"""

from __future__ import annotations

import mujoco
import numpy as np


class CameraRenderer:
    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = width, height
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        self._model: mujoco.MjModel | None = None
        self._ctx: mujoco.MjrContext | None = None
        self._scene: mujoco.MjvScene | None = None
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.zeros((height, width, 3), dtype=np.uint8)

    def _bind(self, model: mujoco.MjModel) -> None:
        if self._model is model:
            return
        self._gl.make_current()
        if self._ctx is not None:
            self._ctx.free()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._scene = mujoco.MjvScene(model, maxgeom=500)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._model = model

    def render(self, model: mujoco.MjModel, data: mujoco.MjData, cam_id: int) -> np.ndarray:
        """RGB image (height, width, 3), top row first. Returns an internal buffer: copy to keep it."""
        self._bind(model)
        self._cam.fixedcamid = cam_id
        mujoco.mjv_updateScene(model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL.value,
                               self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        return self._rgb[::-1]

    def close(self) -> None:
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None
        self._gl.free()
