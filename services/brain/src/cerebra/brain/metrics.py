"""Prometheus metrics of one brain app (own registry, so several apps can live in one process).

With several worker processes (PROMETHEUS_MULTIPROC_DIR set before prometheus_client is first
imported) every process writes its values to files there and `exposition()` reports their sum
(gauges: live processes only; the queue depth summed, readiness the minimum).
"""

from __future__ import annotations

import os

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest, multiprocess

from cerebra.common.metrics import LATENCY_BUCKETS_S

# Every status /act answers with (docs/CONTRACTS.md, Brain HTTP API): each series exists from the start.
ACT_STATUSES = (200, 400, 405, 408, 413, 422, 499, 502, 503, 504)   # 499: the client disconnected mid-body


class BrainMetrics:
    def __init__(self, backend: str, model: str, device: str) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.requests = Counter("cerebra_brain_requests_total", "/act requests by backend and HTTP status",
                                ["backend", "status"], registry=r)
        self.latency = Histogram("cerebra_brain_request_latency_seconds", "/act latency, request to response",
                                 ["backend"], buckets=LATENCY_BUCKETS_S, registry=r)
        self.inference = Histogram("cerebra_brain_inference_seconds", "time inside the backend (decode + infer)",
                                   ["backend"], buckets=LATENCY_BUCKETS_S, registry=r)
        self.parse_failures = Counter("cerebra_brain_parse_failures_total",
                                      "model outputs that could not be parsed into an action", ["backend"], registry=r)
        self.queue_depth = Gauge("cerebra_brain_queue_depth", "/act requests waiting for or in the backend",
                                 ["backend"], registry=r, multiprocess_mode="livesum")
        self.rejected = Counter("cerebra_brain_overload_rejections_total", "/act requests refused with 503 (queue full)",
                                ["backend"], registry=r)
        self.model_load = Gauge("cerebra_brain_model_load_seconds", "time the backend took to load", ["backend"],
                                registry=r, multiprocess_mode="livemax")
        self.ready = Gauge("cerebra_brain_ready", "1 when the backend is loaded and serving", ["backend"], registry=r,
                           multiprocess_mode="livemin")
        self.state_defaults = Counter("cerebra_brain_state_defaults_total",
                                      "observation.state values filled from LEROBOT_STATE_DEFAULTS, by key",
                                      ["backend", "key"], registry=r)
        self.info = Gauge("cerebra_brain_info", "the configured backend, model and device",
                          ["backend", "model", "device"], registry=r, multiprocess_mode="livemax")
        self._info: tuple[str, str, str] | None = None
        self.set_info(backend, model, device)
        self.backend = backend
        # Pre-bound children: labels() is a dict lookup under a lock; do it once.
        self.latency_b = self.latency.labels(backend)
        self.inference_b = self.inference.labels(backend)
        self.queue_b = self.queue_depth.labels(backend)
        self.rejected_b = self.rejected.labels(backend)
        # Every known labelled series exists from the start at 0 (rate() works from the first scrape,
        # and in multiprocess mode a series nobody touched would not be exported at all).
        self._status = {status: self.requests.labels(backend, str(status)) for status in ACT_STATUSES}
        for metric in (self.parse_failures, self.rejected, self.model_load, self.ready, self.latency, self.inference):
            metric.labels(backend)

    def known_state_keys(self, keys: list[str]) -> None:
        """Start the state-defaults counter of each key a default is configured for at 0."""
        for key in keys:
            self.state_defaults.labels(self.backend, key)

    def set_info(self, backend: str, model: str, device: str) -> None:
        if self._info is not None:
            self.info.labels(*self._info).set(0)   # what other worker processes read of the old series
        self.info.clear()
        self._info = (backend, model, device)
        self.info.labels(*self._info).set(1)

    def exposition(self) -> bytes:
        """The text format of /metrics: this app's registry, or every worker process's sum."""
        directory = os.environ.get("PROMETHEUS_MULTIPROC_DIR")
        if not directory:
            return generate_latest(self.registry)
        merged = CollectorRegistry()
        multiprocess.MultiProcessCollector(merged, path=directory)
        return generate_latest(merged)

    def count(self, status: int) -> None:
        """Count one /act answer (a pre-bound child for every known status)."""
        child = self._status.get(status)
        if child is None:
            child = self._status[status] = self.requests.labels(self.backend, str(status))
        child.inc()
