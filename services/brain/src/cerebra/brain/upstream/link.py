"""One model server as the brain sees it: up or down (a background prober), which structured-output
mode it accepts, and whether the image reaches the model (start-up checks).

The prober makes a cheap call (GET /v1/models, GET /api/tags) every `interval_s`; it never
generates. The start-up checks (one tiny generation per mode tried, two for the image check) run
once: at construction when the server answers, otherwise as soon as the prober first sees it up.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Literal, Protocol

from cerebra.brain.policy import BrainError, ConfigError, NotReadyError, UpstreamUnavailableError
from cerebra.brain.upstream.imagecheck import ImageVerdict

log = logging.getLogger("cerebra.brain.upstream")


Liveness = Literal["up", "down", "timeout"]


@dataclass(frozen=True)
class Verdict:
    """What a server answered to a request in one mode: accepted (2xx), refused the format, or failed."""

    outcome: Literal["accepted", "refused", "failed"]
    detail: str = ""
    status: int = 0            # the HTTP status of a failed answer (0: no answer)


class Hooks(Protocol):
    """The backend-specific calls the link needs."""

    def alive(self) -> Liveness:
        """The cheap liveness call: up (an answer below HTTP 500), down, or timeout."""

    def try_mode(self, mode: str) -> Verdict:
        """A tiny text-only generation in `mode`."""

    def check_image(self) -> ImageVerdict: ...

    def try_two_images(self) -> Verdict:
        """A tiny generation with two images, the camera's and the map's (accepted or refused; a
        BrainError when the server cannot be asked now)."""


@dataclass(frozen=True)
class LinkConfig:
    who: str                   # "cloud", "ollama"
    model: str                 # the upstream's model name
    order: tuple[str, ...]     # modes to try, best first
    forced: str | None         # a mode the settings force (no probing), None = auto
    image_check: str           # refuse, warn, off
    image_setting: str         # the env name of image_check, for messages
    two_images: bool = False   # VLM_MAP_IMAGE: every request carries a second image (the map)
    interval_s: float = 1.0
    auth_hint: str = ""        # what to check when the upstream refuses our credentials (401/403)
    route_hint: str = ""       # ... when it has no such route (404)
    recheck_s: float = 10.0    # how often an upstream refused that way is asked again


# A generation answered with these can never succeed as configured: wrong credentials, wrong route.
UNSERVABLE = {401: "refuses our credentials", 403: "refuses our credentials", 404: "has no such route"}


class UpstreamLink:
    def __init__(self, cfg: LinkConfig, hooks: Hooks) -> None:
        self.cfg = cfg
        self.hooks = hooks
        self.mode = cfg.forced or cfg.order[0]
        self.up = False
        self.checked = False
        self.image = "off" if cfg.image_check == "off" else "unchecked"
        # Does the server take the map as a second image: off (no map), skipped (image checks off),
        # unchecked, passed, refused (then, with image_check warn, the map is not sent).
        self.map_check = "off" if not cfg.two_images else "skipped" if cfg.image_check == "off" else "unchecked"
        self.refused: str | None = None   # why the brain will not serve (image check, deferred)
        self.unservable: Verdict | None = None   # a start-up generation refused for auth or route
        self.refused_at = -math.inf
        self.inflight = 0                 # our generations waiting on the upstream now
        self.last_generation_end = -math.inf
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- start-up ---------------------------------------------------------------------------------
    def start_up(self) -> None:
        """At construction: check the server now if it answers (ConfigError if the image does not
        reach the model and the setting says refuse); otherwise leave it to the prober."""
        self.up = self.hooks.alive() == "up"
        if not self.up:
            log.warning("%s: the upstream does not answer yet; checks run once it does", self.cfg.who)
            return
        try:
            self.discover()
        except BrainError as err:   # went away meanwhile: the prober runs the checks when it is back
            self.up = False
            log.warning("%s: start-up checks interrupted: %s", self.cfg.who, err.detail)

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"{self.cfg.who}-prober", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()

    def discover(self) -> None:
        """Pick the mode and check the image; ConfigError when the image is dropped and refused."""
        with self._lock:
            if self.checked:
                return
            self.unservable = None
            if self.cfg.forced is None:
                self.mode = self._select(self.cfg.order) or self.mode
            else:
                self._note_unservable(self.hooks.try_mode(self.mode))
            if self.unservable is not None:
                self.refused, self.refused_at = self._unservable_reason(self.unservable), time.monotonic()
                log.error("%s", self.refused)
                return
            self._check_image()
            self._check_two_images()
            self.checked = True
            self.refused = None
        log.info("%s: upstream ready, response format %s, image check %s", self.cfg.who, self.mode, self.image)

    def _select(self, modes: tuple[str, ...]) -> str | None:
        """The first mode the server accepts; None when it failed for another reason (cannot tell)."""
        for mode in modes:
            verdict = self.hooks.try_mode(mode)
            if verdict.outcome == "accepted":
                return mode
            if verdict.outcome == "failed":
                if self._note_unservable(verdict):
                    return None
                log.warning("%s: probing response format %s failed (%s)", self.cfg.who, mode, verdict.detail)
                return None
            log.info("%s: the upstream refuses response format %s (%s)", self.cfg.who, mode, verdict.detail)
        return modes[-1] if modes else None

    def _note_unservable(self, verdict: Verdict) -> bool:
        if verdict.outcome == "failed" and verdict.status in UNSERVABLE:
            self.unservable = verdict
            return True
        return False

    def _unservable_reason(self, verdict: Verdict) -> str:
        hint = self.cfg.auth_hint if verdict.status in (401, 403) else self.cfg.route_hint
        return (f"{self.cfg.who}: the upstream {UNSERVABLE[verdict.status]} (HTTP {verdict.status} to a tiny "
                f"generation): every /act would fail" + (f"; check {hint}" if hint else ""))

    def _check_image(self) -> None:
        if self.cfg.image_check == "off":
            return
        verdict = self.hooks.check_image()
        self.image = verdict.outcome
        if verdict.outcome == "passed":
            log.info("%s: the image reaches model %s (%s)", self.cfg.who, self.cfg.model, verdict.reason)
            return
        if verdict.outcome == "unknown":
            log.warning("%s: image check for model %s: %s", self.cfg.who, self.cfg.model, verdict.reason)
            return
        msg = (f"{self.cfg.who} model {self.cfg.model!r} does not see the camera image: {verdict.reason} "
               f"(a text-only model or server?); {self.cfg.image_setting}=warn serves anyway")
        if self.cfg.image_check == "refuse":
            raise ConfigError(msg)
        log.error("%s", msg)

    def _check_two_images(self) -> None:
        if self.map_check != "unchecked":
            return
        verdict = self.hooks.try_two_images()
        if verdict.outcome == "accepted":
            self.map_check = "passed"
            log.info("%s: the upstream takes the map as a second image", self.cfg.who)
            return
        self.map_check = "refused"
        msg = (f"{self.cfg.who} model {self.cfg.model!r} refuses a request with two images ({verdict.detail}; "
               "its answer is in the log) and VLM_MAP_IMAGE=true sends the map as a second image: let the "
               "server take two images per prompt (vLLM: --limit-mm-per-prompt '{\"image\": 2}'), use a model "
               f"that takes several, or set VLM_MAP_IMAGE=false; {self.cfg.image_setting}=warn serves without "
               "the map")
        if self.cfg.image_check == "refuse":
            raise ConfigError(msg)
        log.error("%s", msg)

    # --- prober -----------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.wait(self.cfg.interval_s):
            self.tick()

    def tick(self) -> None:
        t0 = time.monotonic()
        state = self.hooks.alive()
        # A server that runs one request at a time (llama-cpp-python) leaves the probe waiting while
        # it generates for us: busy, not gone. Refused connections and idle timeouts are gone.
        overlapped = self.inflight > 0 or self.last_generation_end >= t0
        alive = state == "up" or (state == "timeout" and overlapped and self.up)
        if alive != self.up:
            log.warning("%s: upstream is %s", self.cfg.who, "back" if alive else "unreachable")
        self.up = alive
        if self.unservable is not None and alive and t0 - self.refused_at >= self.cfg.recheck_s:
            self.refused = None   # ask again: the key or the route may have been fixed upstream
        if not alive or self.checked or self.refused:
            return
        try:
            self.discover()
        except ConfigError as err:
            self.refused = str(err)
            log.error("%s", err)
        except BrainError as err:   # it went away during the checks: try again on the next tick
            log.warning("%s: start-up checks interrupted: %s", self.cfg.who, err.detail)

    def mark_down(self) -> None:
        self.up = False

    # --- serving ----------------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        return self.up and self.checked and self.refused is None

    def ensure_open(self) -> None:
        """Fail fast when the prober already knows the upstream cannot serve."""
        if self.refused:
            raise NotReadyError(self.refused)
        if not self.up:
            raise UpstreamUnavailableError(f"{self.cfg.who}: the upstream is unreachable",
                                           retry_after_s=2 * self.cfg.interval_s)
        if not self.checked:
            raise UpstreamUnavailableError(f"{self.cfg.who}: start-up checks of the upstream are pending",
                                           retry_after_s=2 * self.cfg.interval_s)

    def on_refusal(self) -> bool:
        """The server seemed to refuse the current mode: probe it and those below; True = switched."""
        if self.cfg.forced is not None:
            return False
        with self._lock:
            order = self.cfg.order
            start = order.index(self.mode) if self.mode in order else 0
            new = self._select(order[start:])
            if new is None or new == self.mode:
                return False
            log.warning("%s: the upstream refuses response format %s; using %s from now on", self.cfg.who,
                        self.mode, new)
            self.mode = new
            return True

    def health(self) -> dict[str, object]:
        out: dict[str, object] = {"ready": self.ready, "upstream_up": self.up, "response_format": self.mode,
                                  "image_check": self.image}
        if self.map_check != "off":
            out["map_image_check"] = self.map_check
        if self.refused:
            out["upstream_error"] = self.refused
        return out
