"""gRPC helpers shared by servers and clients: health + reflection, waiting, retrying UNAVAILABLE."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable
from typing import TypeVar

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

T = TypeVar("T")
log = logging.getLogger("cerebra.grpc")


def add_health_and_reflection(server: grpc.Server, service_names: Iterable[str]) -> health.HealthServicer:
    """Register the standard health service (all NOT_SERVING until set) and server reflection."""
    servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(servicer, server)
    names = list(service_names)
    for name in ["", *names]:
        servicer.set(name, health_pb2.HealthCheckResponse.NOT_SERVING)
    reflection.enable_server_reflection([*names, health.SERVICE_NAME, reflection.SERVICE_NAME], server)
    return servicer


def set_serving(servicer: health.HealthServicer, service_names: Iterable[str], serving: bool = True) -> None:
    status = health_pb2.HealthCheckResponse.SERVING if serving else health_pb2.HealthCheckResponse.NOT_SERVING
    for name in ["", *service_names]:
        servicer.set(name, status)


def check_health(channel: grpc.Channel, service: str = "", timeout_s: float = 1.0) -> bool:
    """True when the server answers SERVING for `service`."""
    try:
        resp = health_pb2_grpc.HealthStub(channel).Check(
            health_pb2.HealthCheckRequest(service=service), timeout=timeout_s)
    except grpc.RpcError:
        return False
    return bool(resp.status == health_pb2.HealthCheckResponse.SERVING)


def wait_for_serving(target: str, service: str = "", timeout_s: float = 30.0) -> None:
    """Block until the server at `target` reports SERVING; raise TimeoutError otherwise."""
    deadline = time.monotonic() + timeout_s
    delay = 0.05
    with grpc.insecure_channel(target) as channel:
        while True:
            if check_health(channel, service, timeout_s=min(1.0, max(0.05, deadline - time.monotonic()))):
                return
            if time.monotonic() >= deadline:
                raise TimeoutError(f"gRPC server at {target} not SERVING after {timeout_s:.0f}s")
            time.sleep(delay)
            delay = min(delay * 2, 0.5)


def call_with_retry[T](fn: Callable[[], T], attempts: int = 5, first_delay_s: float = 0.1,
                    max_delay_s: float = 2.0) -> T:
    """Call `fn`, retrying on UNAVAILABLE with exponential backoff; other errors propagate at once."""
    delay = first_delay_s
    for attempt in range(1, attempts + 1):
        try:
            return fn()
        except grpc.RpcError as err:
            if err.code() != grpc.StatusCode.UNAVAILABLE or attempt == attempts:
                raise
            log.debug("UNAVAILABLE (attempt %d/%d), retrying in %.2fs", attempt, attempts, delay)
            time.sleep(delay)
            delay = min(delay * 2, max_delay_s)
    raise AssertionError("unreachable")
