"""The arm's scene as the sim reads it from the MuJoCo model: supports per scenario, the workspace that
fits the task, an error naming a support the safety layer could not guard."""

from __future__ import annotations

import mujoco
import pytest

from cerebra.common.arm import ARM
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
