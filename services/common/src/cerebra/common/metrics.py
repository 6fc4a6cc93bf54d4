"""A tiny HTTP server for gRPC services: Prometheus `/metrics` plus `/healthz` and `/readyz`.

FastAPI services mount `metrics_response()` instead. Health probes (Docker,
Kubernetes) use `/healthz` (process alive) and `/readyz` (ready to serve).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from prometheus_client import CONTENT_TYPE_LATEST, REGISTRY, CollectorRegistry, generate_latest

# Latency buckets from 1 ms to 30 s, shared so dashboards can compare services.
LATENCY_BUCKETS_S = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)


def metrics_response(registry: CollectorRegistry = REGISTRY) -> tuple[bytes, str]:
    return generate_latest(registry), CONTENT_TYPE_LATEST


class _QuietServer(ThreadingHTTPServer):
    """A probe that resets its connection (Docker, Kubernetes, load balancers) is not an error."""

    def handle_error(self, request: object, client_address: object) -> None:
        import sys

        if isinstance(sys.exc_info()[1], ConnectionError):
            return
        super().handle_error(request, client_address)  # type: ignore[arg-type]


class MetricsServer:
    """Serves /metrics, /healthz and /readyz on its own thread."""

    def __init__(self, host: str, port: int, ready: Callable[[], bool] = lambda: True,
                 registry: CollectorRegistry = REGISTRY) -> None:
        ready_fn, reg = ready, registry

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                path = self.path.split("?", 1)[0]
                if path == "/metrics":
                    body, ctype = metrics_response(reg)
                    self._send(200, body, ctype)
                elif path == "/healthz":
                    self._send(200, b'{"ok": true}\n', "application/json")
                elif path == "/readyz":
                    ok = ready_fn()
                    self._send(200 if ok else 503, b'{"ready": %s}\n' % (b"true" if ok else b"false"),
                               "application/json")
                else:
                    self._send(404, b'{"detail": "not found"}\n', "application/json")

            def _send(self, code: int, body: bytes, ctype: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, format: str, *args: object) -> None:  # noqa: A002
                pass

        self._server = _QuietServer((host, port), Handler)
        self._server.daemon_threads = True
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._server.serve_forever, name="metrics-http", daemon=True)

    def start(self) -> MetricsServer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()
