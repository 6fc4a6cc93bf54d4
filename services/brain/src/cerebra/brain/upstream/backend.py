"""What the upstream backends (cloud, ollama) share: one model server behind an `UpstreamLink`.

The link is built and checked in the constructor (start-up checks name the setting) and its
liveness prober starts on `load()`. Such a backend keeps no episode state and serves one request
at a time (the server queues anyway).
"""

from __future__ import annotations

import httpx

from cerebra.brain.upstream.link import LinkConfig, UpstreamLink


class UpstreamBackend:
    device = "remote"
    decode_width = 1   # the JPEG goes upstream as is; a tiny decode only proves it is an image
    concurrent = False
    stateless = False
    link: UpstreamLink

    def connect(self, cfg: LinkConfig, timeout_s: float, probe_timeout_s: float) -> None:
        """HTTP clients for generations and for probes, then the link's start-up checks."""
        self.client = httpx.Client(timeout=httpx.Timeout(timeout_s, connect=5.0), trust_env=False)
        self.probe_client = httpx.Client(timeout=probe_timeout_s, trust_env=False)
        self.link = UpstreamLink(cfg, self)  # type: ignore[arg-type]
        self.link.start_up()

    def load(self) -> None:
        self.link.start()

    def reset(self) -> None:
        pass
