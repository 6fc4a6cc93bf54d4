"""One generation through an UpstreamLink, the same for every HTTP backend: fail fast while the
upstream is known to be down, resend once after a refused format, honest errors, strict parsing."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from cerebra.brain import vlm
from cerebra.brain.backends._http import LOGGED_BODY_CHARS, Reply, unparsable, upstream_status_error
from cerebra.brain.policy import Action, BrainError
from cerebra.brain.upstream import formats
from cerebra.brain.upstream.imagecheck import ImageVerdict, compare_tokens, tiny_jpeg_b64, token_count
from cerebra.brain.upstream.link import UpstreamLink, Verdict

log = logging.getLogger("cerebra.brain.upstream")


def probe_verdict(send: Callable[[], Reply]) -> Verdict:
    """What the server said to a tiny request in one mode."""
    try:
        reply = send()
    except BrainError as err:
        return Verdict("failed", err.detail)
    if reply.status == 200:
        return Verdict("accepted")
    if formats.may_be_refusal(reply.status, reply.text):
        return Verdict("refused", f"HTTP {reply.status}: {reply.text[:200]}")
    return Verdict("failed", f"HTTP {reply.status}", reply.status)


def _send(link: UpstreamLink, send: Callable[[str], Reply]) -> Reply:
    link.inflight += 1   # one generation at a time per backend (Policy.concurrent is False)
    try:
        return send(link.mode)
    except BrainError as err:
        if err.status == 503:   # no connection: the prober would learn it within a second anyway
            link.mark_down()
        raise
    finally:
        link.last_generation_end = time.monotonic()
        link.inflight -= 1


def generate(link: UpstreamLink, send: Callable[[str], Reply]) -> Reply:
    """`send(mode)` in the link's mode; a 200 reply or the BrainError to answer with."""
    link.ensure_open()
    reply = _send(link, send)
    if reply.status != 200 and formats.may_be_refusal(reply.status, reply.text) and link.on_refusal():
        reply = _send(link, send)
    if reply.status != 200:
        raise upstream_status_error(link.cfg.who, reply, 2 * link.cfg.interval_s)
    return reply


def parse(who: str, raw: str | None, body: str, max_lin: float, max_ang: float) -> Action:
    """The action in the model's text; a logged, counted ModelOutputError otherwise."""
    if raw is None:
        raise unparsable(who, "the answer has no message text", body)
    return vlm.parse_logged(who, raw, max_lin, max_ang)

def image_verdict(send: Callable[[str | None], Reply], counter: str, *path: str) -> ImageVerdict:
    """`send(image_b64 or None)` without an image, with the small and with the large test JPEG;
    the prompt token counts (at `path` in the answers) tell whether the model sees images."""
    counts: list[int | None] = []
    for image in (None, tiny_jpeg_b64(), tiny_jpeg_b64(noisy=True)):
        try:
            reply = send(image)
        except BrainError as err:
            return ImageVerdict("unknown", err.detail)
        if reply.status != 200:   # text first: a server that fails it says nothing about images
            if image is None:
                return ImageVerdict("unknown", f"HTTP {reply.status} to a text-only request")
            return ImageVerdict("dropped", f"HTTP {reply.status} to a request with an image")
        counts.append(token_count(reply.data, *path))
    return compare_tokens(counts[0], counts[1], counts[2], counter)


def two_images_verdict(who: str, send: Callable[[], Reply]) -> Verdict:
    """What the server said to a tiny request with two images. A BrainError (no answer) and a busy
    server (429, 503) are raised: the link asks again once it can."""
    reply = send()
    if reply.status == 200:
        return Verdict("accepted")
    if reply.status in (429, 503):
        raise upstream_status_error(who, reply)
    log.warning("%s: a request with two images got HTTP %d: %s", who, reply.status, reply.text[:LOGGED_BODY_CHARS])
    return Verdict("refused", f"HTTP {reply.status}")
