"""Limits on what the brain may answer: at most 1 MiB read (the rest never), action_dt_s at most 1 s,
and numbers too large for a float counted as bad answers (not `unreachable`)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from cerebra.cerebellum.brain import MAX_ANSWER_BYTES, BrainClient, BrainRequest, parse_act_response

OK_ACTION = b'{"action": {"linear_x": 0.1, "angular_z": 0.0}, "model": "m"'
BODIES: dict[str, tuple[bytes, bool]] = {   # path -> (body, send Content-Length)
    "/big/act": (OK_ACTION + b', "pad": "' + b"x" * (50 * 1024 * 1024) + b'"}', True),
    "/bigchunked/act": (OK_ACTION + b', "pad": "' + b"x" * (4 * 1024 * 1024) + b'"}', False),
    "/hugeint/act": (b'{"action": {"linear_x": 1' + b"0" * 400 + b', "angular_z": 0}}', True),
    "/hugerdigits/act": (b'{"action": {"linear_x": 1' + b"0" * 5000 + b', "angular_z": 0}}', True),
    "/dt/act": (OK_ACTION + b', "actions": [{"linear_x": 0.1, "angular_z": 0}], "action_dt_s": 1e308}', True),
    "/fine/act": (OK_ACTION + b', "actions": [{"linear_x": 0.1, "angular_z": 0}], "action_dt_s": 1.0}', True),
    "/badimage/act": (b'{"action": {"linear_x": 0.0, "angular_z": 0.0}, "model": "m", "raw": "image unusable", '
                      b'"image_error": "image is not a JPEG or PNG"}', True),
    "/blind/act": (OK_ACTION + b', "images_used": false}', True),
}


class Handler(BaseHTTPRequestHandler):
    sent: dict[str, int] = {}

    def log_message(self, *args: object) -> None:
        pass

    def do_POST(self) -> None:
        self.rfile.read(int(self.headers.get("content-length", 0)))
        body, with_length = BODIES[self.path]
        self.send_response(200)
        self.send_header("content-type", "application/json")
        if with_length:
            self.send_header("content-length", str(len(body)))
        else:
            self.send_header("connection", "close")
        self.end_headers()
        sent = 0
        try:
            for i in range(0, len(body), 65536):
                self.wfile.write(body[i:i + 65536])
                sent += 65536
        except (BrokenPipeError, ConnectionResetError):
            pass
        Handler.sent[self.path] = sent


@pytest.fixture(scope="module")
def server() -> Iterator[str]:
    srv = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()


def ask(base: str, path: str):
    client = BrainClient(base + path, 20.0, parse_act_response).start()
    try:
        return client.submit(BrainRequest(0, {"instruction": "go"}, 0.0)).result(30)
    finally:
        client.close()


@pytest.mark.parametrize("path,detail", [("/big", "more than"), ("/bigchunked", "larger than"),
                                         ("/hugeint", "unusable number"), ("/hugerdigits", "not JSON"),
                                         ("/dt", "above the maximum spacing")])
def test_oversized_or_absurd_answers_are_bad_answers(server, path, detail):
    res = ask(server, path)
    assert (res.ok, res.reason) == (False, "bad_answer") and detail in res.detail, res


def test_a_large_answer_is_not_read_whole(server):
    ask(server, "/big")
    assert Handler.sent.get("/big/act", 0) < 50 * 1024 * 1024   # the client hung up early
    assert MAX_ANSWER_BYTES == 1024 * 1024


def test_an_answer_within_the_limits_is_used(server):
    res = ask(server, "/fine")
    assert res.ok and res.action_dt_s == 1.0 and len(res.chunk) == 1


def test_an_answer_that_could_not_use_the_image_is_a_bad_image_failure(server):
    """The brain answers schema-valid base64 that is no image with 200, the zero action and image_error:
    a failure named bad_image (its zero action is no decision and is not used)."""
    res = ask(server, "/badimage")
    assert (res.ok, res.reason) == (False, "bad_image") and "not a JPEG or PNG" in res.detail, res
    assert res.action is None


def test_an_answer_may_say_it_never_looks_at_the_images(server):
    assert ask(server, "/blind").images_used is False and ask(server, "/fine").images_used is True
