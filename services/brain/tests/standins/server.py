"""A loopback HTTP server in a thread that can stop (connection refused), come back on the same
port, or freeze (accept, never answer). Subclasses implement `route`."""

from __future__ import annotations

import contextlib
import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


@dataclass
class Answer:
    status: int
    payload: Any                      # dict/list -> JSON, bytes -> as is
    headers: dict[str, str] = field(default_factory=dict)


@dataclass
class Seen:
    method: str
    path: str
    headers: dict[str, str]
    body: Any


class StandInServer:
    def __init__(self, port: int = 0, start: bool = True) -> None:
        self.requests: list[Seen] = []
        self.frozen = False   # POSTs (generations) hang; GETs (liveness) still answer
        self.hung = False     # every request hangs: a frozen process
        self.serial = False   # one request at a time, GETs included (llama-cpp-python's model lock)
        self.post_delay_s = 0.0
        self._lock = threading.Lock()
        self.port = port
        self._server: ThreadingHTTPServer | None = None
        if start:
            self.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def route(self, method: str, path: str, body: Any) -> Answer:
        raise NotImplementedError

    def posts(self, path_end: str = "") -> list[Seen]:
        return [r for r in self.requests if r.method == "POST" and r.path.endswith(path_end)]

    def start(self) -> None:
        outer = self

        class Handler(BaseHTTPRequestHandler):
            # HTTP/1.0: one request per connection, so stop() really cuts the brain off.
            def _serve(self, method: str) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(length) if length else b""
                body = json.loads(raw) if raw else None
                while outer.hung or (outer.frozen and method == "POST"):
                    time.sleep(0.05)
                outer.requests.append(Seen(method, self.path, dict(self.headers), body))
                with outer._lock if outer.serial else contextlib.nullcontext():
                    if method == "POST":
                        time.sleep(outer.post_delay_s)
                    ans = outer.route(method, self.path, body)
                data = ans.payload if isinstance(ans.payload, bytes) else json.dumps(ans.payload).encode()
                try:
                    self.send_response(ans.status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    for k, v in ans.headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def do_GET(self) -> None:
                self._serve("GET")

            def do_POST(self) -> None:
                self._serve("POST")

            def log_message(self, *args: object) -> None:
                pass

        server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        server.daemon_threads = True
        self.port = server.server_address[1]
        self._server = server
        threading.Thread(target=server.serve_forever, daemon=True).start()

    def stop(self) -> None:
        """Gone: the port refuses connections (open keep-alive connections are cut too)."""
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None

    def close(self) -> None:
        self.frozen = self.hung = False
        self.stop()

