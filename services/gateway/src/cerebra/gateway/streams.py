"""The endless responses: MJPEG camera frames and Server-Sent Events (status, scan, upstream up/down).

Each generator reads the robot's shared keep-latest `Feed`s, sends at most one item per
`min_interval_s`, and returns when the gateway begins its shutdown (`closing` is set).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

from fastapi import HTTPException

from cerebra.gateway.convert import observation_to_dict, status_to_dict
from cerebra.gateway.metrics import GatewayMetrics
from cerebra.gateway.upstream import Feed, RobotLink
from cerebra.v1 import sim_pb2

KEEP_ALIVE_S = 15.0


@dataclass(frozen=True)
class StreamConfig:
    metrics: GatewayMetrics
    closing: asyncio.Event
    min_interval_s: float


def sse(event: str, data: Any) -> bytes:
    """One Server-Sent Event with compact JSON data."""
    return f"event: {event}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode()


def mjpeg_part(jpeg: bytes) -> bytes:
    """One part of a `multipart/x-mixed-replace; boundary=frame` stream."""
    return b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: " + str(len(jpeg)).encode() + b"\r\n\r\n" \
        + jpeg + b"\r\n"


async def latest_observation(link: RobotLink, timeout_s: float, camera: bool = False) -> sim_pb2.Observation:
    """A recent observation of the robot's sim (`camera`: from the feed with the frames, else the one
    without); 404 without a sim address, 503 when none comes."""
    feed = link.camera_feed if camera else link.obs_feed
    if feed is None:
        raise HTTPException(404, f"robot {link.id!r} has no sim address configured, so no live view")
    obs = await feed.wait_fresh(timeout_s, newer_than=time.monotonic() - 5.0)
    if obs is None and feed.error is None:
        obs = feed.value  # stream healthy but quiet: a lockstep sim publishes only while it is stepped
    if obs is None:
        detail = feed.error or f"no observation from the sim of robot {link.id!r} at {link.spec.sim_addr} yet"
        raise HTTPException(503, detail)
    return obs


def pick_frame(obs: sim_pb2.Observation, name: str | None) -> sim_pb2.CameraFrame | None:
    """The frame of camera `name` in an observation; without a name the robot's first camera (the mobile
    base's `frame`, else the first of the named `frames`, as the arm sends). None when it has no such camera."""
    frames = [obs.frame] if obs.frame.jpeg else []
    frames += [f for f in obs.frames if f.jpeg]
    if not name:
        return frames[0] if frames else None
    return next((f for f in frames if f.name == name), None)


def camera_names(obs: sim_pb2.Observation) -> list[str]:
    return [f.name for f in ([obs.frame] if obs.frame.jpeg else []) + list(obs.frames) if f.jpeg and f.name]


def camera_frame(link: RobotLink, obs: sim_pb2.Observation, name: str | None) -> sim_pb2.CameraFrame:
    """`pick_frame`, or 404 naming the cameras the robot has."""
    frame = pick_frame(obs, name)
    if frame is None:
        have = ", ".join(camera_names(obs)) or "none"
        raise HTTPException(404, f"robot {link.id!r} has no camera {name!r} (cameras: {have})" if name
                            else f"robot {link.id!r} sent no camera image")
    return frame


FRAME_WAIT_S = 2.0   # a camera feed just (re)opened: how long to wait for an observation carrying the frame


async def latest_camera_frame(link: RobotLink, timeout_s: float, name: str | None) -> sim_pb2.CameraFrame:
    """The latest frame of camera `name` from the camera feed. A feed that was just opened (frames on
    demand: it subscribes only while a viewer is connected) may first show an observation without that
    camera's frame; newer ones are awaited for up to FRAME_WAIT_S before the 404 naming the cameras."""
    obs = await latest_observation(link, timeout_s, camera=True)
    deadline = time.monotonic() + min(FRAME_WAIT_S, timeout_s)
    feed = link.camera_feed
    while pick_frame(obs, name) is None and feed is not None and (left := deadline - time.monotonic()) > 0:
        newer = await feed.wait_fresh(left, newer_than=time.monotonic())
        if newer is None:
            break
        obs = newer
    return camera_frame(link, obs, name)


async def mjpeg_frames(feed: Feed, cfg: StreamConfig, name: str | None = None) -> AsyncIterator[bytes]:
    """Each new frame of camera `name` (see pick_frame) of the feed once, as MJPEG parts."""
    cfg.metrics.stream_clients.labels("camera").inc()
    try:
        async with feed.subscribe() as ev:
            seen = -1
            ev.set()
            while True:
                await ev.wait()
                ev.clear()
                if cfg.closing.is_set():
                    return
                obs = feed.value
                frame = pick_frame(obs, name) if obs is not None and feed.version != seen else None
                if frame is not None:
                    seen = feed.version
                    yield mjpeg_part(frame.jpeg)
                    await asyncio.sleep(cfg.min_interval_s)
    finally:
        cfg.metrics.stream_clients.labels("camera").dec()


def _feed_events(robot: str, name: str, feed: Feed, was_up: bool | None) -> tuple[list[bytes], bool]:
    """Events for one feed's new state: `upstream` when its health changed, then its value."""
    ok = feed.error is None
    out = [] if ok == was_up else [sse("upstream", {"robot": robot, "upstream": name, "ok": ok,
                                                    "detail": feed.error})]
    if ok and feed.value is not None:
        if name == "cerebellum":
            out.append(sse("status", status_to_dict(robot, feed.value)))
        else:
            out.append(sse("scan", observation_to_dict(robot, feed.value)))
    return out, ok


async def status_events(link: RobotLink, want_scan: bool, cfg: StreamConfig) -> AsyncIterator[bytes]:
    """SSE: `status` from the cerebellum, `scan` from the sim (when wanted), `upstream` on up/down."""
    cfg.metrics.stream_clients.labels("status").inc()
    feeds = [("cerebellum", link.status_feed)]
    if want_scan and link.obs_feed is not None:
        feeds.append(("sim", link.obs_feed))
    ev = asyncio.Event()
    seen = {name: -1 for name, _ in feeds}
    up: dict[str, bool | None] = {name: None for name, _ in feeds}
    try:
        async with contextlib.AsyncExitStack() as stack:
            for _, feed in feeds:
                await stack.enter_async_context(feed.subscribe(ev))
            yield b"retry: 2000\n\n"
            ev.set()
            while True:
                try:
                    await asyncio.wait_for(ev.wait(), KEEP_ALIVE_S)
                except TimeoutError:
                    yield b": keep-alive\n\n"
                    continue
                ev.clear()
                if cfg.closing.is_set():
                    return
                for name, feed in feeds:
                    if feed.version in (seen[name], 0):
                        continue
                    seen[name] = feed.version
                    events, up[name] = _feed_events(link.id, name, feed, up[name])
                    for event in events:
                        yield event
                await asyncio.sleep(cfg.min_interval_s)
    finally:
        cfg.metrics.stream_clients.labels("status").dec()
