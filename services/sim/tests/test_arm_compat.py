"""The robosuite-on-MuJoCo-4 adapter, one test per changed MuJoCo API (cerebra.sim.arm.compat)."""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from cerebra.sim.arm import compat

XML = """
<mujoco>
  <worldbody>
    <body name="box" pos="0 0 1"><freejoint name="free"/><geom type="box" size=".1 .1 .1" mass="2"/>
      <body name="arm" pos=".2 0 0"><joint name="hinge" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 .3 0 0" size=".02" mass=".5"/></body></body>
    <body name="ball" pos="1 0 1"><joint name="ball" type="ball"/><geom type="sphere" size=".1"/></body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def sim() -> Any:  # robosuite's MjSim (no type hints)
    compat.apply()
    from robosuite.utils.binding_utils import MjSim

    s = MjSim.from_xml_string(XML)
    s.forward()
    return s


def dense_inertia(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out


def test_mj_fullM_takes_robosuite_argument_order(sim: Any) -> None:  # noqa: N802
    """MuJoCo >= 3.10 takes (m, d, dst); robosuite calls (m, dst, data.qM)."""
    from robosuite.controllers.parts import controller

    dst = np.zeros((sim.model.nv, sim.model.nv))
    controller.mujoco.mj_fullM(sim.model._model, dst, sim.data.qM)  # robosuite's own call, as written
    expected = dense_inertia(sim.model._model, sim.data._data)
    assert np.array_equal(dst, expected) and expected[0, 0] == pytest.approx(2.5)
    new_order = np.zeros_like(dst)
    compat.mj_fullM(sim.model._model, sim.data._data, new_order)  # the new order passes straight through
    assert np.array_equal(new_order, expected)


def test_data_qM_is_served_although_mujoco_dropped_it(sim: Any) -> None:  # noqa: N802
    """MuJoCo >= 3.11 has no MjData.qM; robosuite's wrapper hands out what mj_fullM needs instead."""
    assert not hasattr(mujoco.MjData, "qM") or hasattr(sim.data, "qM")
    assert isinstance(sim.data.qM, compat.SparseInertia) and sim.data.qM.data is sim.data._data


def test_joint_addresses_with_numpy_joint_types(sim: Any) -> None:
    """MuJoCo >= 3.12 enums no longer equal np.int32 values; robosuite's address lookup asserted on that."""
    assert isinstance(sim.model.jnt_type[0], np.integer)
    assert sim.model.get_joint_qpos_addr("free") == (0, 7)
    assert sim.model.get_joint_qpos_addr("hinge") == 7
    assert sim.model.get_joint_qpos_addr("ball") == (8, 12)
    assert sim.model.get_joint_qvel_addr("free") == (0, 6)
    assert sim.model.get_joint_qvel_addr("hinge") == 6
    assert sim.model.get_joint_qvel_addr("ball") == (7, 10)
    assert compat.joint_addr(np.int32(3), np.int32(5), {}) == 5
    with pytest.raises(ValueError, match="unknown joint type"):
        compat.joint_addr(np.int32(9), 0, {})


def test_apply_is_idempotent(sim: Any) -> None:
    from robosuite.controllers.parts import controller

    shim = controller.mujoco
    compat.apply()
    assert controller.mujoco is shim
    assert mujoco.mj_fullM is not compat.mj_fullM  # MuJoCo itself is left alone
