"""Prometheus metrics of one gateway app (own registry, so tests can build several apps)."""

from __future__ import annotations

from collections.abc import Iterable

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from cerebra.common.metrics import LATENCY_BUCKETS_S

RESULTS = {"instructions": ("accepted", "upstream_error"), "stops": ("ok", "upstream_error")}
DOWN_CODE_NAMES = ("UNAVAILABLE", "DEADLINE_EXCEEDED")
UNARY_METHODS = ("SetInstruction", "Stop", "GetStatus", "GetBrainDebug")  # the cerebellum's
SIM_UNARY_METHODS = ("GetRobotSpec",)
STREAM_KINDS = ("camera", "status")


class GatewayMetrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter("cerebra_gateway_requests_total", "HTTP requests by route and status code",
                                ["method", "route", "code"], registry=r)
        self.request_seconds = Histogram("cerebra_gateway_request_seconds", "HTTP request latency (non-streaming)",
                                         ["route"], buckets=LATENCY_BUCKETS_S, registry=r)
        self.instructions = Counter("cerebra_gateway_instructions_total", "instructions by robot and result",
                                    ["robot", "result"], registry=r)
        self.stops = Counter("cerebra_gateway_stops_total", "stop requests by robot and result",
                             ["robot", "result"], registry=r)
        self.upstream_errors = Counter("cerebra_gateway_upstream_errors_total",
                                       "failed gRPC calls to an upstream by gRPC code",
                                       ["robot", "upstream", "code"], registry=r)
        self.upstream_seconds = Histogram("cerebra_gateway_upstream_seconds", "unary gRPC call latency",
                                          ["upstream", "method"], buckets=LATENCY_BUCKETS_S, registry=r)
        self.auth_failures = Counter("cerebra_gateway_auth_failures_total", "requests refused with 401",
                                     registry=r)
        self.rate_limited = Counter("cerebra_gateway_rate_limited_total", "instructions refused with 429",
                                    registry=r)
        self.stream_clients = Gauge("cerebra_gateway_stream_clients", "open streaming connections by kind",
                                    ["kind"], registry=r)
        self.upstream_up = Gauge("cerebra_gateway_upstream_up", "1 when the upstream answered its last health check",
                                 ["robot", "upstream"], registry=r)

    def init_robot_labels(self, robots: Iterable[tuple[str, bool]]) -> None:
        """Export every known label set at 0 from the start: Prometheus' increase() over a series
        misses its first event when the series only appears with it. `robots` = (id, has a sim)."""
        for robot, has_sim in robots:
            for result in RESULTS["instructions"]:
                self.instructions.labels(robot, result)
            for result in RESULTS["stops"]:
                self.stops.labels(robot, result)
            for upstream in ("cerebellum", "sim") if has_sim else ("cerebellum",):
                for code in DOWN_CODE_NAMES:
                    self.upstream_errors.labels(robot, upstream, code)
        for method in UNARY_METHODS:
            self.upstream_seconds.labels("cerebellum", method)
        for method in SIM_UNARY_METHODS:
            self.upstream_seconds.labels("sim", method)
        for kind in STREAM_KINDS:
            self.stream_clients.labels(kind)

    def init_route_labels(self, routes: Iterable[tuple[str, str, int]]) -> None:
        """The same for the HTTP routes: (method, route template, usual status code)."""
        for method, route, code in routes:
            self.requests.labels(method, route, str(code))
            if "stream" not in route and "mjpeg" not in route:
                self.request_seconds.labels(route)
