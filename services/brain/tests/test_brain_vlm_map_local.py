"""VLM_MAP_IMAGE with the local-model backend: the map goes to the processor as a second image (a tiny
random Qwen2-VL built in a temp folder, as in test_brain_local_model.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from brain_testutil import scene
from nav_scenes import context_v2, room, sweep

from cerebra.brain.nav.context import Pose
from cerebra.brain.policy import Observation
from cerebra.brain.settings import BrainSettings

pytestmark = pytest.mark.slow
OFFLINE = {"HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}
MAP_ON = {"VLM_MAP_IMAGE": "true", "VLM_MAP_IMAGE_PX": "64"}
POSE = Pose(0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory) -> Path:
    pytest.importorskip("transformers")
    from brain_tinymodels import tiny_qwen2_vl

    return tiny_qwen2_vl(tmp_path_factory.mktemp("vlm") / "answers", answers_json=True)


def _obs(ctx: dict | None) -> Observation:
    return Observation("go to the white cylinder", b"", "", sensor_context=ctx, image_bgr=scene())


def test_the_processor_gets_the_map_as_a_second_image(model_dir, monkeypatch):
    from cerebra.brain.backends.local_model import LocalModelPolicy

    for k, v in {**OFFLINE, **MAP_ON}.items():
        monkeypatch.setenv(k, v)
    policy = LocalModelPolicy(BrainSettings(backend="local-model", local_model_dir=str(model_dir)))
    policy.load()
    with_map = policy.model_inputs(_obs(context_v2(POSE, sweep(POSE, room(2.0)))))
    assert with_map["image_grid_thw"].shape[0] == 2
    without = policy.model_inputs(_obs({"source": "laser_scan", "scan": {"ok": True}}))
    assert without["image_grid_thw"].shape[0] == 1
    assert policy.health()["map_image"]["px"] == 64


def test_a_local_model_answers_with_the_map_image_on(model_dir, brain_factory):
    brain = brain_factory("--backend", "local-model", "--local-model-dir", str(model_dir), "--local-temperature",
                          "0", "--local-max-new-tokens", "4", env={**OFFLINE, **MAP_ON}, ready_timeout_s=240)
    r = brain.act(sensor_context=context_v2(POSE, sweep(POSE, room(2.0))))
    assert r.status_code == 200, r.text
    assert r.json()["action"] == {"linear_x": 0.1, "angular_z": -0.2}
    assert brain.client.get("/health").json()["map_image"]["orientation"] == "robot-up"
