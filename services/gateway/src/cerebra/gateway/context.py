"""What every part of one gateway app shares: settings, metrics, robot links and the closing flag."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from cerebra.gateway.alerts import AlertBoard
from cerebra.gateway.metrics import GatewayMetrics
from cerebra.gateway.security import RateLimiter
from cerebra.gateway.settings import GatewaySettings
from cerebra.gateway.upstream import RobotLink


@dataclass
class GatewayContext:
    settings: GatewaySettings
    metrics: GatewayMetrics
    links: dict[str, RobotLink]
    default_id: str
    limiter: RateLimiter
    closing: asyncio.Event = field(default_factory=asyncio.Event)
    alerts: AlertBoard = field(default_factory=AlertBoard)

    @classmethod
    def build(cls, settings: GatewaySettings) -> GatewayContext:
        metrics = GatewayMetrics()
        links = {spec.id: RobotLink(spec, metrics, settings.upstream_timeout_s, settings.stream_hz)
                 for spec in settings.robot_list()}
        return cls(settings, metrics, links, settings.default_robot_id(),
                   RateLimiter(settings.rate_limit_per_min, settings.rate_limit_burst))

    @property
    def min_interval_s(self) -> float:
        """Shortest gap between two events or frames of one stream."""
        return 1.0 / self.settings.stream_hz

    def begin_shutdown(self) -> None:
        """End every open stream now, so a SIGTERM with browsers attached exits at once."""
        self.closing.set()
        for link in self.links.values():
            for feed in (link.status_feed, link.obs_feed, link.camera_feed):
                if feed is not None:
                    feed.wake()
