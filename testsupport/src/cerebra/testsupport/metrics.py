"""One reader of Prometheus /metrics text for the tests. A series that is not on the page is an error, never a
0: `value(...) == 0` must not pass because a metric was renamed or its label set never exported."""

from __future__ import annotations

import re
from dataclasses import dataclass

from prometheus_client.parser import text_string_to_metric_families


class MissingSeriesError(AssertionError):
    """No sample on the page has this name and these labels."""


@dataclass(frozen=True)
class Sample:
    name: str
    labels: dict[str, str]
    value: float


def samples(text: str) -> list[Sample]:
    """Every sample on a /metrics page (counters as `<name>_total`, histograms as `_bucket`/`_sum`/`_count`)."""
    return [Sample(s.name, dict(s.labels), float(s.value))
            for fam in text_string_to_metric_families(text) for s in fam.samples]


def matching(text: str, name: str, labels: dict[str, str]) -> list[Sample]:
    return [s for s in samples(text) if s.name == name and all(s.labels.get(k) == v for k, v in labels.items())]


def has(text: str, name: str, **labels: str) -> bool:
    """The page has at least one sample `name` carrying `labels`."""
    return bool(matching(text, name, labels))


def selector(series: str) -> tuple[str, dict[str, str]]:
    """'name{a="x",b="y"}' (as the page writes a series) -> (name, labels)."""
    name, _, rest = series.partition("{")
    return name, dict(re.findall(r'(\w+)="([^"]*)"', rest))


def value(text: str, name: str, **labels: str) -> float:
    """The sum of the samples `name` that carry `labels` (every label set when none are given);
    MissingSeriesError, naming what the page has under that name, when there is none."""
    found = matching(text, name, labels)
    if not found:
        near = sorted({f"{s.name}{s.labels}" for s in samples(text) if s.name.startswith(name.rsplit("_", 1)[0])})
        raise MissingSeriesError(f"no series {name}{labels or ''} on the page" +
                                 (f"; it has {', '.join(near[:12])}" if near else ""))
    return sum(s.value for s in found)
