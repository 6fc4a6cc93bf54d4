"""gRPC links from the gateway to one robot's cerebellum and sim.

Unary calls use short deadlines so an upstream that is down becomes a 503 at
once, never a hang. Streams (cerebellum WatchStatus, sim StreamObservations)
are shared by every browser watching that robot through a `Feed`: one gRPC
stream per robot, keep-latest, started on the first subscriber and closed a
few seconds after the last one leaves, reconnecting with backoff meanwhile.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc

from cerebra.gateway.metrics import GatewayMetrics
from cerebra.gateway.settings import RobotSpec
from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2, sim_pb2_grpc

log = logging.getLogger("cerebra.gateway.upstream")

# Reconnect quickly after an upstream restarts (gRPC's default backoff grows to 120 s).
CHANNEL_OPTIONS = [
    ("grpc.initial_reconnect_backoff_ms", 200),
    ("grpc.min_reconnect_backoff_ms", 200),
    ("grpc.max_reconnect_backoff_ms", 2000),
    ("grpc.max_receive_message_length", 16 * 1024 * 1024),
]
DOWN_CODES = {grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED, grpc.StatusCode.CANCELLED}


class UpstreamError(Exception):
    """A failed call to a robot's cerebellum or sim, with what an HTTP client needs to know."""

    def __init__(self, robot: str, upstream: str, addr: str, code: grpc.StatusCode, detail: str) -> None:
        self.robot, self.upstream, self.addr, self.code, self.detail = robot, upstream, addr, code, detail
        super().__init__(self.message)

    @property
    def down(self) -> bool:
        return self.code in DOWN_CODES

    @property
    def message(self) -> str:
        if self.down:
            what = "did not answer in time" if self.code == grpc.StatusCode.DEADLINE_EXCEEDED else "is unreachable"
            return f"{self.upstream} of robot {self.robot!r} at {self.addr} {what} ({self.code.name}: {self.detail})"
        return f"{self.upstream} of robot {self.robot!r} refused the call ({self.code.name}): {self.detail}"


CAMERA_LINGER_S = 1.0   # the camera subscription outlives its last client this long (a page reload)


class Feed:
    """Latest value of one upstream stream, shared by many subscribers (keep-latest, never queues)."""

    def __init__(self, name: str, source: Callable[[], AsyncIterator[Any]], linger_s: float = 5.0) -> None:
        self.name = name
        self._source = source
        self._linger_s = linger_s
        self.value: Any = None
        self.error: str | None = None
        self.version = 0
        self.updated_at = 0.0  # time.monotonic() of the last value
        self._waiters: set[asyncio.Event] = set()
        self._subs = 0
        self._task: asyncio.Task[None] | None = None
        self._linger: asyncio.TimerHandle | None = None

    def _bump(self) -> None:
        self.version += 1
        for ev in self._waiters:
            ev.set()

    def wake(self) -> None:
        """Wake every subscriber without a new value (they check why, e.g. the server is closing)."""
        for ev in self._waiters:
            ev.set()

    def publish(self, value: Any) -> None:
        self.value, self.error, self.updated_at = value, None, time.monotonic()
        self._bump()

    def fail(self, error: str) -> None:
        if error != self.error:
            self.error = error
            self._bump()

    @contextlib.asynccontextmanager
    async def subscribe(self, event: asyncio.Event | None = None) -> AsyncIterator[asyncio.Event]:
        """Yield an Event that is set whenever the value or error changes (share one across feeds)."""
        ev = event or asyncio.Event()
        self._waiters.add(ev)
        self._subs += 1
        if self._linger:
            self._linger.cancel()
            self._linger = None
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._run(), name=f"feed-{self.name}")
        try:
            yield ev
        finally:
            self._waiters.discard(ev)
            self._subs -= 1
            if self._subs == 0:
                self._linger = asyncio.get_running_loop().call_later(self._linger_s, self._stop_if_idle)

    async def wait_fresh(self, timeout_s: float, newer_than: float = 0.0) -> Any:
        """Wait for a value updated after `newer_than` (monotonic); return it, or None after the timeout."""
        async with self.subscribe() as ev:
            deadline = time.monotonic() + timeout_s
            while True:
                if self.value is not None and self.updated_at > newer_than:
                    return self.value
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                ev.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(ev.wait(), left)

    def _stop_if_idle(self) -> None:
        self._linger = None
        if self._subs == 0 and self._task is not None:
            self._task.cancel()
            self._task = None

    async def _run(self) -> None:
        delay = 0.2
        while True:
            try:
                async for value in self._source():
                    self.publish(value)
                    delay = 0.2
            except asyncio.CancelledError:
                raise
            except UpstreamError as err:
                self.fail(err.message)
            except Exception as err:  # keep the feed alive whatever an upstream does
                log.exception("feed %s failed", self.name)
                self.fail(f"{self.name}: {err}")
            await asyncio.sleep(delay)
            delay = min(delay * 2, 2.0)

    async def close(self) -> None:
        if self._linger:
            self._linger.cancel()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
            self._task = None


class RobotLink:
    """One robot: its cerebellum (instructions, status) and optionally its sim (live view)."""

    def __init__(self, spec: RobotSpec, metrics: GatewayMetrics, timeout_s: float = 1.0,
                 stream_hz: float = 10.0) -> None:
        self.spec = spec
        self.id = spec.id
        self.metrics = metrics
        self.timeout_s = timeout_s
        self.stream_hz = stream_hz
        self._cereb_channel: grpc.aio.Channel | None = None
        self._sim_channel: grpc.aio.Channel | None = None
        self.status_feed = Feed(f"{self.id}/status", self._status_source)
        # Two sim subscriptions (frames on demand): scan, odometry and state without images for the status
        # stream and /scan; the camera frames only while a camera client is connected (and a moment after).
        self.obs_feed: Feed | None = Feed(f"{self.id}/observations", self._obs_source) if spec.sim_addr else None
        self.camera_feed: Feed | None = (Feed(f"{self.id}/camera", self._camera_source, linger_s=CAMERA_LINGER_S)
                                         if spec.sim_addr else None)

    # --- lifecycle (inside the running event loop: aio channels bind to it) ---
    def open(self) -> None:
        self._cereb_channel = grpc.aio.insecure_channel(self.spec.cerebellum_addr, options=CHANNEL_OPTIONS)
        self.cerebellum = cerebellum_pb2_grpc.CerebellumStub(self._cereb_channel)
        if self.spec.sim_addr:
            self._sim_channel = grpc.aio.insecure_channel(self.spec.sim_addr, options=CHANNEL_OPTIONS)
            self.sim = sim_pb2_grpc.SimStub(self._sim_channel)

    async def close(self) -> None:
        await self.status_feed.close()
        for feed in (self.obs_feed, self.camera_feed):
            if feed:
                await feed.close()
        for ch in (self._cereb_channel, self._sim_channel):
            if ch is not None:
                await ch.close(grace=None)

    # --- errors ---
    def _error(self, upstream: str, err: grpc.aio.AioRpcError) -> UpstreamError:
        addr = self.spec.cerebellum_addr if upstream == "cerebellum" else self.spec.sim_addr
        self.metrics.upstream_errors.labels(self.id, upstream, err.code().name).inc()
        return UpstreamError(self.id, upstream, addr, err.code(), err.details() or "")

    async def _unary(self, method: str, call: Any, request: Any, upstream: str = "cerebellum") -> Any:
        start = time.monotonic()
        try:
            return await call(request, timeout=self.timeout_s)
        except grpc.aio.AioRpcError as err:
            raise self._error(upstream, err) from None
        finally:
            self.metrics.upstream_seconds.labels(upstream, method).observe(time.monotonic() - start)

    # --- cerebellum ---
    async def set_instruction(self, text: str, instruction_id: str = "",
                              time_limit_s: float = 0.0) -> cerebellum_pb2.InstructionAck:
        req = cerebellum_pb2.SetInstructionRequest(text=text, id=instruction_id, time_limit_s=time_limit_s)
        return await self._unary("SetInstruction", self.cerebellum.SetInstruction, req)

    async def get_task(self, task_id: str) -> cerebellum_pb2.Task:
        return await self._unary("GetTask", self.cerebellum.GetTask, cerebellum_pb2.GetTaskRequest(id=task_id))

    async def list_tasks(self) -> cerebellum_pb2.TaskList:
        return await self._unary("ListTasks", self.cerebellum.ListTasks, cerebellum_pb2.ListTasksRequest())

    async def stop(self) -> cerebellum_pb2.InstructionAck:
        return await self._unary("Stop", self.cerebellum.Stop, cerebellum_pb2.StopRequest())

    async def get_status(self) -> cerebellum_pb2.Status:
        return await self._unary("GetStatus", self.cerebellum.GetStatus, cerebellum_pb2.GetStatusRequest())

    async def get_brain_debug(self) -> cerebellum_pb2.BrainDebug:
        return await self._unary("GetBrainDebug", self.cerebellum.GetBrainDebug, cerebellum_pb2.GetBrainDebugRequest())

    async def _status_source(self) -> AsyncIterator[cerebellum_pb2.Status]:
        yield await self.get_status()  # an initial value even when the loop is idle (lockstep)
        call = self.cerebellum.WatchStatus(cerebellum_pb2.WatchStatusRequest(min_interval_s=1.0 / self.stream_hz))
        status: cerebellum_pb2.Status
        async for status in self._relay("cerebellum", call):
            yield status

    # --- sim (watched only, never driven) ---
    async def get_robot_spec(self) -> sim_pb2.RobotSpec:
        """Which robot the sim serves (kind, action and state names, cameras); needs a sim address."""
        return await self._unary("GetRobotSpec", self.sim.GetRobotSpec, sim_pb2.GetRobotSpecRequest(), "sim")

    async def _obs_source(self) -> AsyncIterator[sim_pb2.Observation]:
        """The sim's observations without images (the sim renders nothing for this subscriber)."""
        req = sim_pb2.StreamObservationsRequest(frames=sim_pb2.FrameSubscription(mode=sim_pb2.FRAMES_NONE),
                                                subscriber_kind="gateway")
        obs: sim_pb2.Observation
        async for obs in self._relay("sim", self.sim.StreamObservations(req)):
            yield obs

    async def _camera_source(self) -> AsyncIterator[sim_pb2.Observation]:
        """Every frame of every camera, subscribed only while a camera client is connected (camera_feed)."""
        req = sim_pb2.StreamObservationsRequest(subscriber_kind="gateway")
        obs: sim_pb2.Observation
        async for obs in self._relay("sim", self.sim.StreamObservations(req)):
            yield obs

    async def _relay[T](self, upstream: str, call: Any) -> AsyncIterator[T]:
        """Items of a server-streaming call; its gRPC error as an UpstreamError naming `upstream`."""
        try:
            async for item in call:
                yield item
        except grpc.aio.AioRpcError as err:
            raise self._error(upstream, err) from None
        finally:
            call.cancel()

    # --- health ---
    async def _healthy(self, channel: grpc.aio.Channel, upstream: str) -> bool:
        try:
            resp = await health_pb2_grpc.HealthStub(channel).Check(
                health_pb2.HealthCheckRequest(service=""), timeout=min(self.timeout_s, 1.0))
            ok = resp.status == health_pb2.HealthCheckResponse.SERVING
        except grpc.aio.AioRpcError:
            ok = False
        self.metrics.upstream_up.labels(self.id, upstream).set(1 if ok else 0)
        return ok

    async def health(self) -> dict[str, Any]:
        checks = [self._healthy(self._cereb_channel, "cerebellum")] if self._cereb_channel else []
        if self._sim_channel is not None:
            checks.append(self._healthy(self._sim_channel, "sim"))
        results = await asyncio.gather(*checks)
        out: dict[str, Any] = {"cerebellum": {"addr": self.spec.cerebellum_addr, "ok": results[0]}}
        out["sim"] = {"addr": self.spec.sim_addr, "ok": results[1]} if self._sim_channel else None
        return out
