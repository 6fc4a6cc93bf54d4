"""A robosuite task's geometry as the arm's safety layer needs it, read from the MuJoCo model.

Supports are the collision geoms of the table and the bins (top, floors, walls), each as the
world-frame box that bounds it. The workspace fits the task: over the supports' footprint, from the
lowest support top up `ARM.workspace_height_m`. Only boxes are supported; another collision shape on
a support is an error that names it (the layer could not keep the robot off it).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from cerebra.common.arm import ARM, Box, Scene

SUPPORT_PREFIXES = ("table", "bin")  # geoms (or their bodies) of the table top and the bins the arm must not strike


class SceneError(ValueError):
    """A support the layer cannot guard."""


def _bounds(model: Any, data: Any, gid: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    half = np.abs(data.geom_xmat[gid].reshape(3, 3)) @ model.geom_size[gid]   # the rotated box's half extents
    c = data.geom_xpos[gid]
    lo, hi = c - half, c + half
    return (float(lo[0]), float(lo[1]), float(lo[2])), (float(hi[0]), float(hi[1]), float(hi[2]))


def support_geoms(model: Any) -> list[int]:
    """Collision geoms whose name or body starts with a support prefix."""
    out = []
    for gid in range(model.ngeom):
        if model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[gid])) or ""
        if name.startswith(SUPPORT_PREFIXES) or body.startswith(SUPPORT_PREFIXES):
            out.append(gid)
    return out


def read_scene(model: Any, data: Any, base_body: str) -> Scene:
    """The scene of a model after mj_forward (geom poses current). SceneError on a non-box support."""
    supports = []
    for gid in support_geoms(model):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[gid])) or ""
        label = name or f"{body}_geom{gid}"
        if model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_BOX:
            raise SceneError(f"support geom {label!r} is a {mujoco.mjtGeom(model.geom_type[gid]).name}, not a box: "
                             "the arm's safety layer guards box supports only")
        lo, hi = _bounds(model, data, gid)
        supports.append(Box(lo, hi, label))
    if not supports:
        raise SceneError("the scene has no support geoms (table or bin): nothing tells the arm where the table is")
    floor = min(b.high[2] for b in supports)
    workspace = Box((min(b.low[0] for b in supports), min(b.low[1] for b in supports), floor),
                    (max(b.high[0] for b in supports), max(b.high[1] for b in supports),
                     floor + ARM.workspace_height_m), "workspace")
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base_body)
    if bid < 0:
        raise SceneError(f"the model has no body {base_body!r} (the robot's base)")
    p = data.xpos[bid]
    return Scene(tuple(supports), workspace, (float(p[0]), float(p[1]), float(p[2])))
