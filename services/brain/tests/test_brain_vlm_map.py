"""VLM_MAP_IMAGE: the cloud and ollama backends send, beside the camera JPEG, a top-down map of the
episode built from each request's sensor_context version 2, as a second image in the upstream's own
wire format (chat completions: a second image_url part; Ollama: a second entry in `images`).
Real brains over loopback against the stand-in upstreams; the map image is decoded and read."""

from __future__ import annotations

import base64
import math
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
from brain_testutil import Brain, start_brain, stop_brain
from nav_scenes import Box, context_v2, room, sweep
from standins.brainproc import brain_log
from standins.ollama import OllamaStandIn
from standins.openai import OpenAIStandIn
from standins.server import StandInServer

from cerebra.brain.nav.context import Pose
from cerebra.common.net import free_port
from cerebra.testsupport.cli import expect_exit_2

PX, SPAN_M = 96, 6.0
MAP_ON = {"VLM_MAP_IMAGE": "true", "VLM_MAP_IMAGE_PX": str(PX), "VLM_MAP_IMAGE_M": str(SPAN_M)}
WALL_AHEAD = [Box(1.5, -3.0, 1.6, 3.0)]   # a wall across the floor 1.5 m in front of a robot at the origin
INSTRUCTION = "go to the white cylinder"
SUMMARY_ONLY = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 1.5}}


def _cloud(srv: OpenAIStandIn, env: dict[str, str] | None = None) -> Brain:
    return start_brain("--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "gpt-test",
                       env=env)


def _ollama(srv: OllamaStandIn, env: dict[str, str] | None = None) -> Brain:
    return start_brain("--backend", "ollama", "--ollama-url", srv.url, "--ollama-model", "qwen2.5vl:3b", env=env)


@pytest.fixture(scope="module")
def servers() -> Iterator[dict[str, StandInServer]]:
    srv = {"cloud": OpenAIStandIn("openai"), "ollama": OllamaStandIn(capabilities=["completion", "vision"])}
    yield srv
    for s in srv.values():
        s.close()


@pytest.fixture(scope="module")
def brains(servers) -> Iterator[dict[tuple[str, bool], Brain]]:
    """(backend, map image on) -> a started brain on that stand-in."""
    started: dict[tuple[str, bool], Brain] = {}
    try:
        for on in (True, False):
            env = MAP_ON if on else None
            started["cloud", on] = _cloud(servers["cloud"], env)
            started["ollama", on] = _ollama(servers["ollama"], env)
        yield started
    finally:
        for b in started.values():
            stop_brain(b)


def _images(backend: str, srv: StandInServer) -> list[str]:
    """The images (base64) of the last generation the stand-in received, in order; text beside them."""
    return _last_user(backend, srv)[1]


def _last_user(backend: str, srv: StandInServer) -> tuple[str, list[str]]:
    body = srv.posts("/chat/completions" if backend == "cloud" else "/api/chat")[-1].body
    user = body["messages"][-1]
    if backend == "ollama":
        return user["content"], list(user.get("images") or [])
    text = "".join(p["text"] for p in user["content"] if p["type"] == "text")
    urls = [p["image_url"]["url"] for p in user["content"] if p["type"] == "image_url"]
    for url in urls[1:]:
        assert url.startswith("data:image/png;base64,"), url[:40]
    return text, [u.partition(",")[2] for u in urls]


def _decode(b64: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return img


def _act(brain: Brain, pose: Pose, shapes: list, instruction: str = INSTRUCTION) -> None:
    r = brain.act(instruction, sensor_context=context_v2(pose, sweep(pose, shapes)))
    assert r.status_code == 200, r.text


def _map_of(brain: Brain, srv: StandInServer, backend: str, pose: Pose, shapes: list,
            instruction: str = INSTRUCTION) -> np.ndarray:
    _act(brain, pose, shapes, instruction)
    images = _images(backend, srv)
    assert len(images) == 2
    return _decode(images[1])


def _black(img: np.ndarray) -> np.ndarray:
    return np.all(img == 0, axis=2)


def _ahead_rows(dist_lo: float, dist_hi: float) -> slice:
    """Image rows (robot-up) whose centres lie between these distances ahead of the robot."""
    m = SPAN_M / PX
    return slice(int(PX / 2 - dist_hi / m), int(math.ceil(PX / 2 - dist_lo / m)))


@pytest.fixture
def fresh(brains, servers):
    """Each test starts a new episode on every brain."""
    for b in brains.values():
        assert b.client.post("/reset").status_code == 200
    for s in servers.values():
        s.requests.clear()
    return brains, servers


@pytest.mark.parametrize("backend", ["cloud", "ollama"])
def test_two_images_with_the_setting_on_one_with_it_off(fresh, backend):
    brains, servers = fresh
    origin = Pose(0.0, 0.0, 0.0)
    _act(brains[backend, True], origin, WALL_AHEAD)
    text, images = _last_user(backend, servers[backend])
    assert len(images) == 2
    assert _decode(images[1]).shape == (PX, PX, 3)
    assert "The second image is a top-down map" in text and "robot-up" in text
    health = brains[backend, True].client.get("/health").json()
    assert health["map_image"] == {"px": PX, "span_m": SPAN_M, "orientation": "robot-up"}
    assert health["map_image_check"] == "passed"

    _act(brains[backend, False], origin, WALL_AHEAD)
    text, images = _last_user(backend, servers[backend])
    assert len(images) == 1 and "second image" not in text
    health = brains[backend, False].client.get("/health").json()
    assert health["map_image"] is False and "map_image_check" not in health


@pytest.mark.parametrize("backend", ["cloud", "ollama"])
def test_no_map_image_without_sensor_context_v2(fresh, backend):
    brains, servers = fresh
    for ctx in (SUMMARY_ONLY, None):
        r = brains[backend, True].act(**({"sensor_context": ctx} if ctx else {}))
        assert r.status_code == 200, r.text
        text, images = _last_user(backend, servers[backend])
        assert len(images) == 1 and "second image" not in text


def test_the_map_shows_the_wall_the_scans_saw_robot_up(fresh):
    brains, servers = fresh
    brain, srv = brains["cloud", True], servers["cloud"]
    img = _map_of(brain, srv, "cloud", Pose(0.0, 0.0, 0.0), WALL_AHEAD)
    black = _black(img)
    wall_rows = _ahead_rows(1.45, 1.65)
    assert black[wall_rows].sum() > PX // 2, "the wall 1.5 m ahead is a black band across the top half"
    assert black.sum() == black[wall_rows].sum(), "nothing else is occupied"
    centre = img[PX // 2, PX // 2]
    assert tuple(int(v) for v in centre) == (0, 0, 255), "the robot is the red disc at the centre"
    assert (img[PX // 2 + 5:PX // 2 + 20, PX // 2] == 255).all(), "the floor behind it is free"

    # Turned left to face +y (same episode): the wall at x = 1.5 m is now on the robot's right.
    img = _map_of(brain, srv, "cloud", Pose(0.0, 0.0, math.pi / 2), WALL_AHEAD)
    black = _black(img)
    cols = np.nonzero(black.any(axis=0))[0]
    m = SPAN_M / PX
    assert cols.size and all(1.4 < (c + 0.5 - PX / 2) * m < 1.7 for c in cols), cols
    assert black[:, cols].sum(axis=0).max() > PX // 4, "a band down the right-hand side"


def test_the_map_keeps_the_episode_and_reset_clears_it(fresh):
    brains, servers = fresh
    brain, srv = brains["cloud", True], servers["cloud"]
    origin = Pose(0.0, 0.0, 0.0)
    small_room = room(half=1.0)   # walls 1 m away: its rays never reach the 1.5 m line
    far_rows, near_rows = _ahead_rows(1.45, 1.65), _ahead_rows(0.95, 1.1)

    _map_of(brain, srv, "cloud", origin, WALL_AHEAD)
    img = _map_of(brain, srv, "cloud", origin, small_room)
    assert _black(img)[far_rows].any(), "the episode's map remembers the wall"

    assert brain.client.post("/reset").status_code == 200
    img = _map_of(brain, srv, "cloud", origin, small_room)
    assert not _black(img)[far_rows].any(), "POST /reset clears the map"
    assert _black(img)[near_rows].any()

    _map_of(brain, srv, "cloud", origin, WALL_AHEAD)
    img = _map_of(brain, srv, "cloud", origin, small_room, instruction="find the white cylinder")
    assert not _black(img)[far_rows].any(), "a new instruction starts a new map"


def test_the_path_travelled_is_drawn(fresh):
    brains, servers = fresh
    brain, srv = brains["ollama", True], servers["ollama"]
    arena = room(half=2.0)
    for i in range(6):
        img = _map_of(brain, srv, "ollama", Pose(-1.0 + 0.2 * i, 0.0, 0.0), arena)
    blue = np.all(img == (255, 0, 0), axis=2)
    rows, cols = np.nonzero(blue)
    m = SPAN_M / PX
    assert rows.size, "a blue trail"
    assert (cols == PX // 2).all() or np.ptp(cols) <= 1, "straight behind the robot (it drove straight ahead)"
    assert 0.6 < (rows.max() + 0.5 - PX / 2) * m < 1.1, "as far back as it drove (1 m)"


@pytest.mark.parametrize("backend", ["cloud", "ollama"])
def test_several_workers_are_refused_naming_the_setting(backend):
    url = f"http://127.0.0.1:{free_port()}"
    args = (["--backend", "cloud", "--cloud-base-url", url + "/v1", "--cloud-model", "m"] if backend == "cloud"
            else ["--backend", "ollama", "--ollama-url", url, "--ollama-model", "m"])
    expect_exit_2("cerebra-brain", ["--host", "127.0.0.1", "--port", "0", "--workers", "2", *args],
                  env={"VLM_MAP_IMAGE": "true"}, must_say=["VLM_MAP_IMAGE=true", "BRAIN_WORKERS"])


def test_a_bad_size_is_refused_naming_it():
    url = f"http://127.0.0.1:{free_port()}"
    expect_exit_2("cerebra-brain", ["--host", "127.0.0.1", "--port", "0", "--backend", "cloud",
                                    "--cloud-base-url", url + "/v1", "--cloud-model", "m"],
                  env={"VLM_MAP_IMAGE": "true", "VLM_MAP_IMAGE_PX": "8"}, must_say=["VLM_MAP_IMAGE_PX"])


def _one_image_server(backend: str) -> StandInServer:
    """vLLM with its old default of one image per prompt; an Ollama model that takes one per message."""
    if backend == "cloud":
        return OpenAIStandIn("vllm", max_images=1)
    return OllamaStandIn(capabilities=["completion", "vision"], single_image=True)


def _args(backend: str, srv: StandInServer) -> list[str]:
    if backend == "cloud":
        return ["--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "qwen2-vl"]
    return ["--backend", "ollama", "--ollama-url", srv.url, "--ollama-model", "qwen2.5vl:3b"]


@pytest.mark.parametrize("backend", ["cloud", "ollama"])
def test_a_server_that_takes_one_image_refuses_to_start_naming_the_setting(backend):
    srv = _one_image_server(backend)
    try:
        expect_exit_2("cerebra-brain", ["--host", "127.0.0.1", "--port", "0", *_args(backend, srv)], env=MAP_ON,
                      must_say=["refuses a request with two images", "VLM_MAP_IMAGE=false",
                                "At most 1 image(s)" if backend == "cloud" else "single image per message"])
    finally:
        srv.close()


@pytest.mark.parametrize("backend", ["cloud", "ollama"])
def test_warn_serves_a_one_image_server_without_the_map(backend):
    srv = _one_image_server(backend)
    check = "CLOUD_IMAGE_CHECK" if backend == "cloud" else "OLLAMA_IMAGE_CHECK"
    brain = start_brain(*_args(backend, srv), env={**MAP_ON, check: "warn"})
    try:
        assert brain.client.get("/health").json()["map_image_check"] == "refused"
        assert "refuses a request with two images" in brain_log(brain)
        _act(brain, Pose(0.0, 0.0, 0.0), WALL_AHEAD)
        text, images = _last_user(backend, srv)
        assert len(images) == 1 and "second image" not in text
    finally:
        stop_brain(brain)
        srv.close()
