"""Calls that hold a server's resources without finishing, as a hostile client would: streams left
open, and calls that send their headers but never their message (a client-streaming call on a unary
method, whose request iterator never yields)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import grpc


class HeaderOnly:
    """`n` calls of `method` on `channel` that send headers and never a message, until closed."""

    def __init__(self, channel: grpc.Channel, method: str, n: int, timeout_s: float = 60.0,
                 streaming: bool = False) -> None:
        """`streaming`: a bidirectional call (e.g. ServerReflectionInfo) that never sends a request."""
        self._release = threading.Event()
        self.futures: list[grpc.Future]
        if streaming:
            bidi = channel.stream_stream(method, request_serializer=bytes, response_deserializer=bytes)
            self.futures = [bidi(self._never(), timeout=timeout_s) for _ in range(n)]
        else:
            call = channel.stream_unary(method, request_serializer=bytes, response_deserializer=bytes)
            self.futures = [call.future(self._never(), timeout=timeout_s) for _ in range(n)]

    def _never(self) -> Iterator[bytes]:
        self._release.wait()
        return
        yield b""   # pragma: no cover (a generator that never yields)

    def codes(self) -> list[grpc.StatusCode | None]:
        """The status of each call that has finished (None: still open)."""
        return [f.code() if f.done() else None for f in self.futures]

    def close(self) -> None:
        for f in self.futures:
            f.cancel()
        self._release.set()


@contextmanager
def header_only(channel: grpc.Channel, method: str, n: int, streaming: bool = False) -> Iterator[HeaderOnly]:
    flood = HeaderOnly(channel, method, n, streaming=streaming)
    try:
        yield flood
    finally:
        flood.close()


@contextmanager
def open_streams(channel: grpc.Channel, method: str, request: bytes, n: int) -> Iterator[list[grpc.Future]]:
    """`n` server-streaming calls of `method` (the raw request bytes), left open and unread."""
    call = channel.unary_stream(method, request_serializer=bytes, response_deserializer=bytes)
    streams = [call(request, timeout=60.0) for _ in range(n)]
    try:
        yield streams
    finally:
        for s in streams:
            s.cancel()
