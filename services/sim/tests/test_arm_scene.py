"""The arm's scene as the sim reads it from the MuJoCo model: supports per scenario, the workspace that
fits the task, an error naming a support the safety layer could not guard."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from cerebra.common.arm import ARM
from cerebra.common.armgeometry import extent, frame
from cerebra.sim.arm.env import BASE_BODY, ArmEnv
from cerebra.sim.arm.scene import SceneError, read_scene


@pytest.fixture(scope="module", params=ARM.scenarios)
def env(request):
    e = ArmEnv(request.param, 8, 8)
    try:
        yield e
    finally:
        e.close()


def test_every_scene_names_its_supports_and_a_workspace_over_them(env):
    scene = env.scene
    assert scene.supports and all(b.name for b in scene.supports)
    lowest_top = min(b.high[2] for b in scene.supports)
    assert scene.workspace.low[2] == pytest.approx(lowest_top)
    for b in scene.supports:   # every support lies under the workspace's footprint
        assert scene.workspace.low[0] <= b.low[0] and b.high[0] <= scene.workspace.high[0]
    base = env.raw.sim.data.body_xpos[env.raw.sim.model.body_name2id(BASE_BODY)]
    assert scene.robot_base == pytest.approx(tuple(base))
    if env.scenario == "pick_place_can":
        # two bins, each a floor and walls; no table: the old fixed table height (0.80) was below their floors
        assert {b.name.split("_")[0] for b in scene.supports} == {"bin1", "bin2"}
        assert lowest_top == pytest.approx(0.82) and max(b.high[2] for b in scene.supports) == pytest.approx(0.90)
        assert scene.workspace.low[1] < -0.45 and scene.workspace.high[1] > 0.5   # both bins inside
    else:
        assert [b.name for b in scene.supports] == ["table_collision"] and lowest_top == pytest.approx(0.80)


def test_a_support_that_is_not_a_box_is_an_error_naming_it():
    spec = mujoco.MjSpec.from_string("""<mujoco><worldbody>
      <body name="robot0_base"/>
      <geom name="table_top" type="box" size="0.4 0.4 0.025" pos="0 0 0.775"/>
      <geom name="table_edge" type="cylinder" size="0.02 0.4" pos="0.4 0 0.78"/>
    </worldbody></mujoco>""")
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with pytest.raises(SceneError, match="table_edge"):
        read_scene(model, data, BASE_BODY)


def _mesh_offsets(env: ArmEnv, prefix: str) -> np.ndarray:
    """World-frame offsets from the grip site of every vertex of the gripper's collision meshes `prefix*`."""
    sim = env.raw.sim
    m, d = sim.model._model, sim.data._data
    site = d.site_xpos[env.raw.robots[0].eef_site_id["right"]]
    out = []
    for gid in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
        if name.startswith(prefix) and name.endswith("_collision") and m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = m.geom_dataid[gid]
            verts = m.mesh_vert[m.mesh_vertadr[mesh]: m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
            out.append(verts @ d.geom_xmat[gid].reshape(3, 3).T + d.geom_xpos[gid] - site)
    assert out, f"no collision mesh named {prefix}*"
    return np.concatenate(out)


@pytest.mark.parametrize("turn", [(0.0, 0.0, 0.0), (0.6, 0.0, 0.0), (0.0, 0.6, 0.0), (0.4, -0.4, 0.8)])
@pytest.mark.parametrize("gripper", [-1.0, 1.0])
def test_the_tool_boxes_bound_the_hand_and_fingers_in_the_frame_of_the_state_quaternion(turn, gripper):
    """The safety layer predicts the hand and fingers from `ARM.hand_box` / `ARM.finger_boxes` turned by
    the state's eef quaternion: their extent must bound the real collision meshes, open or shut, turned
    any way (a box along the wrong axis let a tilted hand touch a bin floor)."""
    env = ArmEnv("lift", 8, 8)
    try:
        out = env.reset(3)
        for _ in range(12):
            out = env.step(np.array([0.0, 0.0, 0.3, *turn, gripper]), frozenset())
        idx = {n: i for i, n in enumerate(ARM.state_names)}
        f = frame(tuple(out.state[idx[n]] for n in ("eef_qx", "eef_qy", "eef_qz", "eef_qw")))
        for prefix, boxes in (("gripper0_right_hand", (ARM.hand_box,)), ("gripper0_right_finger", ARM.finger_boxes)):
            lo, hi = extent(boxes, f)
            pts = _mesh_offsets(env, prefix)
            assert (pts.min(axis=0) >= np.array(lo) - 1e-3).all() and (pts.max(axis=0) <= np.array(hi) + 1e-3).all(), \
                (prefix, pts.min(axis=0), lo, pts.max(axis=0), hi)
    finally:
        env.close()
