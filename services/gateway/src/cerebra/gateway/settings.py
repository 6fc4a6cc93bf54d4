"""Gateway settings: env `GATEWAY_*` and CLI flags, validated at start-up.

Robots: one robot from `cerebellum_addr` + `sim_addr`, or a fleet from
`GATEWAY_ROBOTS="r0=cerebellum-0:50052|sim-0:50051,r1=cerebellum-1:50052|sim-1:50051"`
(the `|sim` part is optional; without it that robot has no live view).
"""

from __future__ import annotations

import ipaddress
import re
from dataclasses import dataclass

from pydantic import Field, ValidationInfo, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

ROBOT_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
ADDR_RE = re.compile(r"^[^\s|,=]+:\d{1,5}$")
DEFAULT_ROBOT_ID = "default"


@dataclass(frozen=True)
class RobotSpec:
    """Where one robot's cerebellum (required) and sim (optional, live view only) listen."""

    id: str
    cerebellum_addr: str
    sim_addr: str = ""


def parse_robots(spec: str) -> list[RobotSpec]:
    """Parse `id=cerebellum_addr[|sim_addr],...`; raise ValueError naming the bad entry."""
    robots: list[RobotSpec] = []
    for raw in spec.split(","):
        entry = raw.strip()
        if not entry:
            continue
        rid, sep, addrs = entry.partition("=")
        rid = rid.strip()
        if not sep or not ROBOT_ID_RE.match(rid):
            raise ValueError(f"entry {entry!r}: expected ID=CEREBELLUM_HOST:PORT[|SIM_HOST:PORT] with an id of "
                             "letters, digits, '_', '.', '-'")
        cereb, _, sim = (part.strip() for part in addrs.partition("|"))
        for name, addr in (("cerebellum", cereb), ("sim", sim)):
            if (addr or name == "cerebellum") and not ADDR_RE.match(addr):
                raise ValueError(f"entry {entry!r}: {name} address {addr!r} is not HOST:PORT")
        if any(r.id == rid for r in robots):
            raise ValueError(f"robot id {rid!r} appears twice")
        robots.append(RobotSpec(rid, cereb, sim))
    return robots


class GatewaySettings(BaseSettings):
    """Every setting is also a flag (`--cerebellum-addr`, `--token-reads`, ...)."""

    model_config = SettingsConfigDict(env_prefix="GATEWAY_", extra="ignore")

    host: str = Field(default="0.0.0.0", description="address to bind")
    port: int = Field(default=8080, ge=0, le=65535, description="HTTP port (API, page, /metrics, /health)")
    cerebellum_addr: str = Field(default="127.0.0.1:50052", description="cerebellum gRPC HOST:PORT (single robot)")
    sim_addr: str = Field(default="127.0.0.1:50051", description="sim gRPC HOST:PORT for the live view; empty = none")
    robots: str = Field(default="", description="fleet: ID=CEREBELLUM[|SIM],...; overrides cerebellum_addr/sim_addr")
    default_robot: str = Field(default="", description="robot served by the single-robot paths; empty = the first")
    token: str = Field(default="", description="bearer token for mutating calls; empty = no auth")
    token_reads: bool = Field(default=False, description="also require the token for reads (status, streams, camera)")
    rate_limit_per_min: float = Field(default=60.0, ge=0, description="instructions per minute per client; 0 = off")
    rate_limit_burst: int = Field(default=10, ge=1, description="instructions a client may send at once")
    upstream_timeout_s: float = Field(default=1.0, gt=0, le=30, description="gRPC deadline for unary calls")
    stream_hz: float = Field(default=10.0, gt=0, le=50, description="max rate of status/scan events and camera frames")
    log_level: str = Field(default="INFO", description="DEBUG, INFO, WARNING, ERROR")
    trusted_proxies: str = Field(default="", description="comma-separated addresses or networks of reverse proxies whose "
                                                 "X-Forwarded-For/-Proto headers are believed ('*' = any); "
                                                 "empty = none: the client is the TCP peer")
    max_body_bytes: int = Field(default=64 * 1024, ge=1, description="largest request body accepted (413 beyond)")
    allow_no_token: bool = Field(default=False, description="start without a token even when reachable beyond "
                                                         "loopback (logged as a warning)")
    published: str = Field(default="", description="the container's port mapping (compose `ports`, e.g. "
                                                   "127.0.0.1:8080:8080); decides whether it is reachable beyond "
                                                   "loopback; empty = judge by host")
    alerts_token: str = Field(default="", description="bearer credential of POST /alerts/webhook (Alertmanager); "
                                                      "empty = alerts_token_file, else the token")
    alerts_token_file: str = Field(default="", description="file holding the webhook credential, created with a "
                                                           "random one when absent (compose shares it with "
                                                           "Alertmanager)")

    @field_validator("cerebellum_addr")
    @classmethod
    def _check_cerebellum(cls, v: str) -> str:
        v = v.strip()
        if not ADDR_RE.match(v):
            raise ValueError("must be HOST:PORT")
        return v

    @field_validator("sim_addr")
    @classmethod
    def _check_sim(cls, v: str) -> str:
        v = v.strip()
        if v and not ADDR_RE.match(v):
            raise ValueError("must be HOST:PORT or empty")
        return v

    @field_validator("robots")
    @classmethod
    def _check_robots(cls, v: str) -> str:
        parse_robots(v)
        return v.strip()

    @field_validator("default_robot")
    @classmethod
    def _check_default(cls, v: str, info: ValidationInfo) -> str:
        v = v.strip()
        ids = [r.id for r in parse_robots(info.data.get("robots", ""))] or [DEFAULT_ROBOT_ID]
        if v and v not in ids:
            raise ValueError(f"not one of the robots {ids}")
        return v

    @field_validator("log_level")
    @classmethod
    def _check_level(cls, v: str) -> str:
        if v.upper() not in {"DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"}:
            raise ValueError("must be DEBUG, INFO, WARNING or ERROR")
        return v.upper()

    @field_validator("trusted_proxies")
    @classmethod
    def _check_proxies(cls, v: str) -> str:
        entries = [e.strip() for e in v.split(",") if e.strip()]
        for e in entries:
            if e != "*":
                try:
                    ipaddress.ip_network(e, strict=False)
                except ValueError:
                    raise ValueError(f"{e!r} is not an IP address or network (e.g. 10.0.0.5, 10.0.0.0/8, *)") from None
        return ",".join(entries)

    def robot_list(self) -> list[RobotSpec]:
        return parse_robots(self.robots) or [RobotSpec(DEFAULT_ROBOT_ID, self.cerebellum_addr, self.sim_addr)]

    def default_robot_id(self) -> str:
        return self.default_robot or self.robot_list()[0].id
