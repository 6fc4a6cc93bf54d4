"""The gateway in front of the arm (robosuite Panda): named cameras, the robot spec, the arm's status fields.

In-process with a stand-in link for the routing rules, then a real arm sim + cerebellum + gateway."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Any, cast

import cv2
import httpx
import numpy as np
import pytest
from fastapi import FastAPI
from gateway_testutil import Gateway, sse_events

from cerebra.common.arm import ARM
from cerebra.common.polling import wait_until
from cerebra.gateway.app import create_app
from cerebra.gateway.context import GatewayContext
from cerebra.gateway.convert import observation_to_dict, status_to_dict
from cerebra.gateway.deps import Access
from cerebra.gateway.routes import robot_router
from cerebra.gateway.settings import GatewaySettings
from cerebra.gateway.upstream import Feed, RobotLink
from cerebra.v1 import cerebellum_pb2, sim_pb2

AGENT, EYE, FRONT = b"\xff\xd8agentview\xff\xd9", b"\xff\xd8eye\xff\xd9", b"\xff\xd8front\xff\xd9"


def arm_observation() -> sim_pb2.Observation:
    """What the arm sim publishes: named frames, named state, no `frame`, no scan."""
    return sim_pb2.Observation(
        sim_time=0.05, episode_id="lift-0", table_contacts=["robot0_link7"],
        frames=[sim_pb2.CameraFrame(name="agentview", jpeg=AGENT, width=128, height=128),
                sim_pb2.CameraFrame(name="robot0_eye_in_hand", jpeg=EYE, width=128, height=128)],
        state=sim_pb2.StateVector(names=list(ARM.state_names), values=[0.1 * i for i in range(len(ARM.state_names))]))


def mobile_observation() -> sim_pb2.Observation:
    return sim_pb2.Observation(frame=sim_pb2.CameraFrame(name="front", jpeg=FRONT, width=320, height=240))


class _Sim:
    """A link whose sim has published one observation and answers GetRobotSpec (the sim's documented shape)."""

    id = "r0"

    def __init__(self, obs: sim_pb2.Observation, kind: str) -> None:
        async def source() -> AsyncIterator[sim_pb2.Observation]:
            yield obs
            await asyncio.Event().wait()

        self.obs_feed = Feed("r0/observations", source)
        self.camera_feed = self.obs_feed   # one stand-in stream serves both feeds
        self.spec = sim_pb2.RobotSpec(kind=kind, name="panda", cameras=[
            sim_pb2.CameraSpec(name=n, width=128, height=128) for n in ARM.camera_names],
            state_names=list(ARM.state_names), scenarios=list(ARM.scenarios),
            action=sim_pb2.ActionSpec(dim=ARM.action_dim, names=list(ARM.action_names), low=list(ARM.action_low),
                                      high=list(ARM.action_high), control_period_s=ARM.control_period_s))

    async def get_robot_spec(self) -> sim_pb2.RobotSpec:
        return self.spec


def _get(link: object, *paths: str) -> list[httpx.Response]:
    ctx = GatewayContext.build(GatewaySettings())
    app = FastAPI()
    app.include_router(robot_router(ctx, Access(ctx.settings, ctx.metrics, ctx.limiter),
                                    lambda: cast(RobotLink, link)))

    async def run() -> list[httpx.Response]:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app), base_url="http://gw") as c:
            out = [await c.get(p) for p in paths]
        await cast(Any, link).obs_feed.close()
        return out

    return asyncio.run(run())


def test_status_json_carries_the_arms_kind_last_action_interventions_and_state() -> None:
    st = cerebellum_pb2.Status(robot_kind="arm", last_action=[0.5, 0.0, -1.0, 0, 0, 0, float("nan")],
                               state=sim_pb2.StateVector(names=["eef_x", "eef_y"], values=[0.1, float("inf")]))
    st.interventions.update({"workspace": 2, "clipped": 5})
    d = status_to_dict("r0", st)
    assert d["robot_kind"] == "arm"
    assert d["last_action"] == [0.5, 0.0, -1.0, 0.0, 0.0, 0.0, None]  # JSON has no NaN
    assert d["interventions"] == {"clipped": 5, "workspace": 2}
    assert d["state"] == {"names": ["eef_x", "eef_y"], "values": [0.1, None]}
    # the mobile base's status: none of the arm's fields
    mobile = status_to_dict("r0", cerebellum_pb2.Status(robot_kind="mobile_base"))
    assert (mobile["last_action"], mobile["interventions"], mobile["state"]) == (None, {}, None)


def test_observation_json_carries_the_arms_frames_state_and_table_contacts() -> None:
    d = observation_to_dict("r0", arm_observation())
    assert [f["name"] for f in d["frames"]] == list(ARM.camera_names) and d["frames"][0]["width"] == 128
    assert d["state"]["names"] == list(ARM.state_names) and d["table_contacts"] == ["robot0_link7"]
    assert d["frame"]["has_image"] is False


def test_camera_routes_serve_a_named_frame_and_name_the_cameras_on_a_miss() -> None:
    agent, eye, first, miss, mjpeg_miss = _get(
        _Sim(arm_observation(), "arm"), "/camera.jpg?name=agentview", "/camera.jpg?name=robot0_eye_in_hand",
        "/camera.jpg", "/camera.jpg?name=front", "/camera.mjpeg?name=nope")
    assert (agent.status_code, agent.content) == (200, AGENT) and agent.headers["content-type"] == "image/jpeg"
    assert (eye.status_code, eye.content) == (200, EYE)
    assert first.content == AGENT  # no name: the robot's first camera
    for r in (miss, mjpeg_miss):
        assert r.status_code == 404 and "cameras: agentview, robot0_eye_in_hand" in r.json()["detail"]


def test_the_mobile_base_camera_is_unchanged() -> None:
    bare, front, miss = _get(_Sim(mobile_observation(), "mobile_base"), "/camera.jpg", "/camera.jpg?name=front",
                             "/camera.jpg?name=agentview")
    assert (bare.status_code, bare.content) == (200, FRONT) and front.content == FRONT
    assert miss.status_code == 404 and "cameras: front" in miss.json()["detail"]


def test_spec_route_says_which_robot_the_sim_serves() -> None:
    (r,) = _get(_Sim(arm_observation(), "arm"), "/spec")
    spec = r.json()
    assert spec["kind"] == "arm" and spec["action"]["names"] == list(ARM.action_names)
    assert [c["name"] for c in spec["cameras"]] == list(ARM.camera_names)
    assert spec["state_names"] == list(ARM.state_names) and spec["scenarios"] == list(ARM.scenarios)


def _decoded(jpeg: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None, "not a JPEG"
    return img


@pytest.mark.slow
def test_arm_gateway_serves_both_cameras_the_state_and_the_spec(arm_gateway: Gateway) -> None:
    with httpx.Client(base_url=arm_gateway.url, timeout=20) as gw:
        spec = gw.get("/spec").json()
        assert spec["kind"] == "arm" and spec["name"] == ARM.name
        images = {}
        for cam in spec["cameras"]:
            r = gw.get("/camera.jpg", params={"name": cam["name"]})
            assert r.status_code == 200, r.text
            images[cam["name"]] = _decoded(r.content)
            assert images[cam["name"]].shape[:2] == (cam["height"], cam["width"])
        assert list(images) == list(ARM.camera_names)
        assert not np.array_equal(*images.values())  # two cameras, two views
        with gw.stream("GET", "/camera.mjpeg", params={"name": "robot0_eye_in_hand"}) as resp:
            assert resp.status_code == 200
            head = b""
            for chunk in resp.iter_bytes():
                head += chunk
                if b"\xff\xd9" in head:
                    break
            assert b"Content-Type: image/jpeg" in head and b"\xff\xd8" in head
        r = gw.get("/camera.jpg", params={"name": "front"})
        assert r.status_code == 404 and "agentview, robot0_eye_in_hand" in r.json()["detail"]
        scan = gw.get("/scan").json()
        assert scan["state"]["names"] == list(ARM.state_names)
        assert all(isinstance(v, float) for v in scan["state"]["values"])
        # the cerebellum drives the arm: its status says so, with the state it saw
        status = wait_until(lambda: (st := gw.get("/status").json())["robot_kind"] == "arm" and st, 60,
                            "the cerebellum to report the arm", swallow=True)
        assert status["state"]["names"] == list(ARM.state_names), status
        assert isinstance(status["interventions"], dict)
        with gw.stream("GET", "/status/stream") as resp:
            kinds = set()
            for event, data in sse_events(resp):
                kinds.add(event)
                if event == "status":
                    assert data["robot_kind"] == "arm" and "interventions" in data
                if event == "scan":   # from the image-less feed: the state, no frames (the sim renders none for it)
                    assert data["state"]["names"] == list(ARM.state_names) and data["frames"] == []
                if {"status", "scan"} <= kinds:
                    break


def test_openapi_documents_the_camera_name_and_the_spec_and_its_latency_is_exported() -> None:
    app = create_app(GatewaySettings())
    doc = app.openapi()
    # the sim's GetRobotSpec latency is exported at 0 from the start, as the cerebellum calls are
    assert app.state.metrics.registry.get_sample_value(
        "cerebra_gateway_upstream_seconds_count", {"upstream": "sim", "method": "GetRobotSpec"}) == 0
    for path in ("/camera.jpg", "/camera.mjpeg", "/robots/{robot_id}/camera.jpg"):
        assert "name" in {p["name"] for p in doc["paths"][path]["get"]["parameters"]}
    assert {"/spec", "/robots/{robot_id}/spec"} <= set(doc["paths"])
    assert {"404", "502", "503"} <= set(doc["paths"]["/spec"]["get"]["responses"])
