"""Alertmanager's webhook in, the set of firing alerts out (for the page and `GET /alerts`).

Alertmanager (`webhook_config`, payload version "4") posts groups of alerts, each `firing` or
`resolved`; the board keeps the firing ones, keyed by Alertmanager's fingerprint (or, without one,
by the label set), and forgets an alert when it is resolved.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Literal

from pydantic import BaseModel, Field, field_validator

SEVERITY_ORDER = {"critical": 0, "error": 1, "warning": 2, "info": 3}


class AlertmanagerAlert(BaseModel):
    status: Literal["firing", "resolved"]
    labels: dict[str, str] = Field(description="alertname, severity, ...")
    annotations: dict[str, str] = Field(default_factory=dict, description="summary, description, ...")
    startsAt: str = Field(description="RFC 3339")  # noqa: N815 (Alertmanager's field names)
    endsAt: str = ""  # noqa: N815
    generatorURL: str = ""  # noqa: N815
    fingerprint: str = ""


class AlertmanagerWebhook(BaseModel):
    """The body Alertmanager's webhook receiver posts (https://prometheus.io/docs/alerting/latest/configuration/)."""

    version: Literal["4"]
    status: Literal["firing", "resolved"]
    alerts: list[AlertmanagerAlert]
    receiver: str = ""
    groupKey: str = ""  # noqa: N815
    truncatedAlerts: int = Field(default=0, ge=0)  # noqa: N815 (Alertmanager's field name)
    groupLabels: dict[str, str] = Field(default_factory=dict)  # noqa: N815
    commonLabels: dict[str, str] = Field(default_factory=dict)  # noqa: N815
    commonAnnotations: dict[str, str] = Field(default_factory=dict)  # noqa: N815
    externalURL: str = ""  # noqa: N815


    @field_validator("truncatedAlerts", mode="before")
    @classmethod
    def _json_integer(cls, v: object) -> object:
        """An integer as JSON Schema has it: 3 and 3.0 are, false and 3.5 and "3" are not."""
        if isinstance(v, bool) or not isinstance(v, int | float) or (isinstance(v, float) and not v.is_integer()):
            raise ValueError("must be an integer")
        return int(v)


class FiringAlert(BaseModel):
    name: str = Field(description="the alertname label")
    severity: str = Field(description="the severity label; empty when the rule sets none")
    summary: str = Field(description="the summary annotation (else the description)")
    since: str = Field(description="when it started firing (RFC 3339, as Alertmanager sent it)")


class AlertsOut(BaseModel):
    alerts: list[FiringAlert] = Field(description="firing alerts, most severe first, then oldest first")


class WebhookAck(BaseModel):
    firing: int = Field(description="alerts firing after this notification")


def alert_key(alert: AlertmanagerAlert) -> str:
    return alert.fingerprint or ",".join(f"{k}={v}" for k, v in sorted(alert.labels.items()))


def to_firing(alert: AlertmanagerAlert) -> FiringAlert:
    notes = alert.annotations
    return FiringAlert(name=alert.labels.get("alertname", ""), severity=alert.labels.get("severity", ""),
                       summary=notes.get("summary") or notes.get("description", ""), since=alert.startsAt)


class AlertBoard:
    """The firing alerts; at most `max_alerts` (the oldest notified are dropped beyond)."""

    def __init__(self, max_alerts: int = 1000) -> None:
        self.max_alerts = max_alerts
        self._firing: OrderedDict[str, FiringAlert] = OrderedDict()
        self._lock = threading.Lock()

    def apply(self, note: AlertmanagerWebhook) -> int:
        """Take one notification in; return how many alerts are firing now."""
        with self._lock:
            for alert in note.alerts:
                key = alert_key(alert)
                self._firing.pop(key, None)
                if alert.status == "firing":
                    self._firing[key] = to_firing(alert)
            while len(self._firing) > self.max_alerts:
                self._firing.popitem(last=False)
            return len(self._firing)

    def firing(self) -> list[FiringAlert]:
        with self._lock:
            alerts = list(self._firing.values())
        return sorted(alerts, key=lambda a: (SEVERITY_ORDER.get(a.severity, len(SEVERITY_ORDER)), a.since))
