"""Who can reach the gateway, and what it needs to start then: reachable from beyond loopback, it starts
only with `GATEWAY_TOKEN`, or with the explicit opt-out `GATEWAY_ALLOW_NO_TOKEN=true` (logged as a warning).

In a container the gateway binds all interfaces and the port mapping decides: compose passes its
`ports` entry as `GATEWAY_PUBLISHED` ("127.0.0.1:8080:8080" is loopback only; "8080:8080" or
"0.0.0.0:8080:8080" is every interface)."""

from __future__ import annotations

import ipaddress
import secrets
from pathlib import Path

ANY_HOSTS = ("", "0.0.0.0", "::", "*")


def is_loopback(host: str) -> bool:
    host = host.strip().strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def published_host(mapping: str) -> str:
    """The host address of a compose port mapping ("" = every interface): `[HOST:]HOSTPORT:PORT`,
    `HOST::PORT`, `[::1]:8080:8080`; a bare port (`8080`) publishes on every interface."""
    m = mapping.strip().split("/")[0]
    if m.startswith("["):
        return m[1:m.index("]")]
    parts = m.split(":")
    return parts[0] if len(parts) >= 3 else ""


def beyond_loopback(host: str, published: str = "") -> bool:
    """Whether clients other than this machine's can reach the gateway."""
    if published.strip():
        return not is_loopback(published_host(published))
    return host.strip() in ANY_HOSTS or not is_loopback(host)


def start_problem(host: str, published: str, token: str, allow_no_token: bool) -> tuple[str, str]:
    """("error", why) when the gateway must not start, ("warning", why) when it starts open on purpose,
    ("", "") otherwise."""
    if token or not beyond_loopback(host, published):
        return "", ""
    where = f"published on {published!r}" if published.strip() else f"bound to {host!r}"
    if allow_no_token:
        return "warning", (f"the gateway is reachable beyond loopback ({where}) WITHOUT a token "
                           "(GATEWAY_ALLOW_NO_TOKEN=true): anyone who can reach it can drive the robot")
    return "error", (f"the gateway would be reachable beyond loopback ({where}) without a token: set "
                     "GATEWAY_TOKEN (or the gateway_token secret), bind/publish on 127.0.0.1, or set "
                     "GATEWAY_ALLOW_NO_TOKEN=true to run it open on purpose")


def alerts_credential(alerts_token: str, alerts_token_file: str, token: str) -> str:
    """The webhook's credential: GATEWAY_ALERTS_TOKEN, else the file GATEWAY_ALERTS_TOKEN_FILE names
    (created with a random token when absent, so Alertmanager beside it can read it), else GATEWAY_TOKEN;
    "" = none (the webhook then refuses every call)."""
    if alerts_token:
        return alerts_token
    if alerts_token_file:
        path = Path(alerts_token_file)
        if not path.exists() or not path.read_text().strip():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(secrets.token_hex(24))
            tmp.replace(path)
        return path.read_text().strip()
    return token
