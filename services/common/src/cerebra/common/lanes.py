"""Priority lanes for a synchronous gRPC server: each method runs on its lane's own thread pool, and each
lane admits at most `max_in_flight` calls (running or waiting for one of its threads); one more gets
RESOURCE_EXHAUSTED at once. Whatever is open on one lane (status streams, reflection streams, calls that
send only their headers and so hold a thread while grpcio waits for their message) can never take the
threads of another, so a lane of its own keeps `Stop` (and the sim's twist path) answering.

grpcio runs server interceptors on its polling thread, before it hands a call to a thread pool, and uses
a behaviour's `experimental_thread_pool` when it has one: the interceptor picks the lane there.
Refusals run on a small pool of their own and never wait for the request message. A request message
that does not decode gets INVALID_ARGUMENT and one log line (grpcio alone answers INTERNAL with a traceback).
What no lane can prevent: calls that send only headers hold a thread of their own lane until they give
up, so that many of them on one lane (16 for the cerebellum's Stop) delay that lane's other calls.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable, Mapping
from concurrent import futures
from dataclasses import dataclass
from typing import Any

import grpc

log = logging.getLogger("cerebra.grpc")
REFUSAL_THREADS = 4


@dataclass(frozen=True)
class LaneSpec:
    """A lane: its name (thread names, refusal messages), threads and admitted-call cap."""

    name: str
    threads: int
    max_in_flight: int

    def __post_init__(self) -> None:
        if self.threads < 1 or self.max_in_flight < self.threads:
            raise ValueError(f"lane {self.name}: need 1 <= threads <= max_in_flight")


class Lane(futures.ThreadPoolExecutor):
    """A thread pool that counts the calls handed to it until each one finishes."""

    def __init__(self, spec: LaneSpec) -> None:
        super().__init__(max_workers=spec.threads, thread_name_prefix=f"grpc-{spec.name}")
        self.spec = spec
        self._lock = threading.Lock()
        self._in_flight = 0

    @property
    def in_flight(self) -> int:
        with self._lock:
            return self._in_flight

    def full(self) -> bool:
        return self.in_flight >= self.spec.max_in_flight

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> futures.Future[Any]:
        with self._lock:
            self._in_flight += 1
        try:
            fut = super().submit(fn, *args, **kwargs)
        except BaseException:
            self._done(None)
            raise
        fut.add_done_callback(self._done)
        return fut

    def _done(self, _fut: object) -> None:
        with self._lock:
            self._in_flight -= 1


def _on(behavior: Callable[..., Any], pool: futures.ThreadPoolExecutor) -> Callable[..., Any]:
    def run(request: Any, context: grpc.ServicerContext) -> Any:
        return behavior(request, context)

    run.experimental_thread_pool = pool  # type: ignore[attr-defined]
    return run


class _Undecodable:
    """A request message that did not parse (what `_tolerant` hands on instead of raising)."""

    def __init__(self, err: Exception) -> None:
        self.err = err


def _tolerant(deserializer: Callable[[bytes], Any] | None) -> Callable[[bytes], Any] | None:
    """A deserializer that never raises: grpcio answers a raising one with INTERNAL and a traceback."""
    if deserializer is None:
        return None

    def parse(data: bytes) -> Any:
        try:
            return deserializer(data)
        except Exception as err:   # DecodeError, and whatever else a parser raises
            return _Undecodable(err)

    return parse


def _refuse_undecodable(context: grpc.ServicerContext, method: str, bad: _Undecodable) -> None:
    log.warning("%s: undecodable request message (%s): INVALID_ARGUMENT", method, type(bad.err).__name__)
    context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"{method}: the request message does not decode")


def _checked(behavior: Callable[..., Any], method: str, streaming: bool) -> Callable[..., Any]:
    """`behavior` that answers INVALID_ARGUMENT (one log line) to a request message that did not decode."""
    def run(request: Any, context: grpc.ServicerContext) -> Any:
        if streaming:
            def messages() -> Any:
                for m in request:
                    if isinstance(m, _Undecodable):
                        _refuse_undecodable(context, method, m)
                    yield m
            return behavior(messages(), context)
        if isinstance(request, _Undecodable):
            _refuse_undecodable(context, method, request)
        return behavior(request, context)

    return run


def _refusal(message: str) -> Callable[..., Any]:
    def refuse(_request: Any, context: grpc.ServicerContext) -> Any:
        context.abort(grpc.StatusCode.RESOURCE_EXHAUSTED, message)

    return refuse


_BEHAVIOURS = ("unary_unary", "unary_stream", "stream_unary", "stream_stream")


def _refused(handler: Any, message: str, pool: futures.ThreadPoolExecutor) -> Any:
    """The handler turned into one that answers RESOURCE_EXHAUSTED without waiting for a request message:
    as a client-streaming handler grpcio calls it at once with the (unread) request iterator."""
    behavior = _on(_refusal(message), pool)
    if handler.response_streaming:
        return handler._replace(request_streaming=True, unary_stream=None, stream_stream=behavior)
    return handler._replace(request_streaming=True, unary_unary=None, stream_unary=behavior)


def _rehome(handler: Any, make: Callable[[Callable[..., Any]], Callable[..., Any]]) -> Any:
    """The handler (grpcio's RpcMethodHandler namedtuple) with its one behaviour replaced by `make(it)`."""
    for field in _BEHAVIOURS:
        behavior = getattr(handler, field)
        if behavior is not None:
            return handler._replace(**{field: make(behavior)})
    return handler


class LaneInterceptor(grpc.ServerInterceptor):  # type: ignore[misc]
    """Routes each method to its lane (`routes`: full method name -> lane name; others to `default`)."""

    def __init__(self, specs: Iterable[LaneSpec], routes: Mapping[str, str], default: str) -> None:
        self.lanes = {s.name: Lane(s) for s in specs}
        unknown = {*routes.values(), default} - set(self.lanes)
        if unknown:
            raise ValueError(f"routes name lanes that do not exist: {sorted(unknown)}")
        self.routes, self.default = dict(routes), default
        self.refusals = futures.ThreadPoolExecutor(REFUSAL_THREADS, thread_name_prefix="grpc-refuse")

    def lane_of(self, method: str) -> Lane:
        return self.lanes[self.routes.get(method, self.default)]

    def intercept_service(self, continuation: Callable[[Any], Any], handler_call_details: Any) -> Any:
        handler = continuation(handler_call_details)
        if handler is None:
            return None
        method = handler_call_details.method
        lane = self.lane_of(method)
        if lane.full():
            msg = (f"{method}: at most {lane.spec.max_in_flight} calls at once on the {lane.spec.name!r} lane; "
                   "retry later")
            return _refused(handler, msg, self.refusals)
        handler = handler._replace(request_deserializer=_tolerant(handler.request_deserializer))
        return _rehome(handler, lambda b: _on(_checked(b, method, handler.request_streaming), lane))

    def shutdown(self) -> None:
        for lane in self.lanes.values():
            lane.shutdown(wait=False, cancel_futures=True)
        self.refusals.shutdown(wait=False, cancel_futures=True)


def laned_server(specs: Iterable[LaneSpec], routes: Mapping[str, str], default: str,
                 options: list[tuple[str, Any]] | None = None) -> tuple[grpc.Server, LaneInterceptor]:
    """A grpc.Server whose calls all run on lanes (its own pool then only serves grpcio's internals)."""
    lanes = LaneInterceptor(specs, routes, default)
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2, thread_name_prefix="grpc-main"),
                         interceptors=[lanes], options=options or [])
    return server, lanes


HEALTH_CHECK = "/grpc.health.v1.Health/Check"
