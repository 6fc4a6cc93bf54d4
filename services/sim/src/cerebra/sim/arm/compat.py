"""Make robosuite 1.5.2 run on MuJoCo 4.0.1 (one venv, one `make install`).

robosuite 1.5.2 was written against MuJoCo 3.3. Three MuJoCo changes break it, each patched here at run
time, in robosuite's own classes and module only (MuJoCo itself is left alone, so the mobile sim is
unaffected):

1. `mj_fullM` changed from `(m, dst, M)` to `(m, d, dst)`: robosuite's controller module gets a
   `mujoco` stand-in whose `mj_fullM` accepts the old call and forwards to the new one.
2. `MjData.qM` is gone: robosuite's `MjData` wrapper gains a `qM` property that hands the old call the
   raw `MjData` (the new `mj_fullM` reads the sparse inertia from it).
3. Joint-type enums no longer compare equal with `np.int32` model values: robosuite's
   `get_joint_qpos_addr` / `get_joint_qvel_addr` get the model value as a Python int first.

`apply()` is idempotent; call it before `robosuite.make`.
"""

from __future__ import annotations

import types
from typing import Any

import mujoco

_QPOS_DIM = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}
_QVEL_DIM = {int(mujoco.mjtJoint.mjJNT_FREE): 6, int(mujoco.mjtJoint.mjJNT_BALL): 3}
_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


class SparseInertia:
    """What `data.qM` now yields: the raw MjData that the new `mj_fullM` reads the inertia from."""

    def __init__(self, data: mujoco.MjData) -> None:
        self.data = data


def mj_fullM(m: mujoco.MjModel, a: Any, b: Any) -> None:  # noqa: N802 (MuJoCo's name)
    """`mj_fullM` taking either the old `(m, dst, qM)` or the new `(m, d, dst)` arguments."""
    if isinstance(b, SparseInertia):
        mujoco.mj_fullM(m, b.data, a)
    else:
        mujoco.mj_fullM(m, a, b)


def _mujoco_shim() -> types.ModuleType:
    shim = types.ModuleType("mujoco_compat")
    shim.__dict__.update({k: v for k, v in vars(mujoco).items() if not k.startswith("__")})
    setattr(shim, "mj_fullM", mj_fullM)  # noqa: B010 (a module attribute mypy cannot see)
    return shim


def joint_addr(joint_type: Any, addr: Any, dims: dict[int, int]) -> int | tuple[int, int]:
    """robosuite's qpos/qvel address rule, with the joint type read as a plain int."""
    jt, start = int(joint_type), int(addr)
    if jt in dims:
        return (start, start + dims[jt])
    if jt not in _ONE_DOF:
        raise ValueError(f"unknown joint type {jt}")
    return start


def _qpos_addr(self: Any, name: str) -> int | tuple[int, int]:
    jid = self.joint_name2id(name)
    return joint_addr(self.jnt_type[jid], self.jnt_qposadr[jid], _QPOS_DIM)


def _qvel_addr(self: Any, name: str) -> int | tuple[int, int]:
    jid = self.joint_name2id(name)
    return joint_addr(self.jnt_type[jid], self.jnt_dofadr[jid], _QVEL_DIM)


def _qm(self: Any) -> SparseInertia:
    return SparseInertia(self._data)


def apply() -> None:
    """Patch robosuite's bindings and controller module (no-op when already applied)."""
    from robosuite.controllers.parts import controller
    from robosuite.utils import binding_utils

    if getattr(controller, "_cerebra_compat", False):
        return
    controller.mujoco = _mujoco_shim()
    if not hasattr(mujoco.MjData, "qM"):
        binding_utils.MjData.qM = property(_qm)
    binding_utils.MjModel.get_joint_qpos_addr = _qpos_addr
    binding_utils.MjModel.get_joint_qvel_addr = _qvel_addr
    controller._cerebra_compat = True


__all__ = ["SparseInertia", "apply", "joint_addr", "mj_fullM"]
