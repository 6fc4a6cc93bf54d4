"""What the upstream backends (cloud, ollama) share: one model server behind an `UpstreamLink`, and
the optional map image (VLM_MAP_IMAGE, cerebra.brain.mapimage).

The link is built and checked in the constructor (start-up checks name the setting) and its
liveness prober starts on `load()`. Without the map image such a backend keeps no episode state;
with it, the episode's map (cleared by reset() and when the instruction changes). Either way it
serves one request at a time (the server queues anyway) in one server process.
"""

from __future__ import annotations

from typing import Any

import httpx

from cerebra.brain import mapimage, vlm
from cerebra.brain.policy import Observation
from cerebra.brain.upstream.link import LinkConfig, UpstreamLink


class UpstreamBackend:
    device = "remote"
    decode_width = 1   # the JPEG goes upstream as is; a tiny decode only proves it is an image
    concurrent = False
    stateless = False
    link: UpstreamLink
    episode_map: mapimage.EpisodeMap | None = None

    def use_map_image(self, workers: int) -> None:
        """VLM_MAP_IMAGE read and checked (ConfigError naming it); call before connect()."""
        self.episode_map = mapimage.episode_map(workers)

    def connect(self, cfg: LinkConfig, timeout_s: float, probe_timeout_s: float) -> None:
        """HTTP clients for generations and for probes, then the link's start-up checks."""
        self.client = httpx.Client(timeout=httpx.Timeout(timeout_s, connect=5.0), trust_env=False)
        self.probe_client = httpx.Client(timeout=probe_timeout_s, trust_env=False)
        self.link = UpstreamLink(cfg, self)  # type: ignore[arg-type]
        self.link.start_up()

    def load(self) -> None:
        self.link.start()

    def reset(self) -> None:
        if self.episode_map is not None:
            self.episode_map.reset()

    def map_image(self, obs: Observation) -> str | None:
        """This request's map image (base64 PNG): None when the setting is off or the request has no
        sensor_context version 2. Call once per request: it folds the scan into the episode's map."""
        if self.episode_map is None or self.link.map_check == "refused":
            return None
        img = self.episode_map.update(obs.instruction, obs.sensor_context)
        return None if img is None else mapimage.png_b64(img)

    def user_text(self, obs: Observation, map_b64: str | None) -> str:
        note = mapimage.prompt_text(self.episode_map.view) if map_b64 and self.episode_map else ""
        return vlm.user_prompt(obs.instruction, obs.sensor_context, note)

    def probe_map_png(self) -> str:
        """The map image the start-up check sends (the map of nothing seen yet)."""
        assert self.episode_map is not None
        return mapimage.probe_png_b64(self.episode_map.view)

    def map_health(self) -> dict[str, Any]:
        return {"map_image": self.episode_map.health() if self.episode_map is not None else False}
