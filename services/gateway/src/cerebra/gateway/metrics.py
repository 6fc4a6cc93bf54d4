"""Prometheus metrics of one gateway app (own registry, so tests can build several apps)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from cerebra.common.metrics import LATENCY_BUCKETS_S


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
