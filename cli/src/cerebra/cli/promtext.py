"""Reading Prometheus /metrics pages for the benchmarks: samples, counters, histogram quantiles.

Also the names of the metrics the benchmarks read (the services define them).
"""

from __future__ import annotations

import math
import urllib.request

TICK = "cerebra_cerebellum_tick_period_seconds"
COMPUTE = "cerebra_cerebellum_tick_compute_seconds"
OBS_TO_TWIST = "cerebra_cerebellum_obs_to_twist_seconds"
OVERRUNS = "cerebra_cerebellum_tick_overruns_total"
OBSERVATIONS = "cerebra_sim_observations_published_total"
RTF = "cerebra_sim_real_time_factor"
BRAIN_REQUESTS = "cerebra_brain_requests_total"
BRAIN_LATENCY = "cerebra_brain_request_latency_seconds"

Page = dict[tuple[str, tuple[tuple[str, str], ...]], float]  # (sample name, sorted labels) -> value


def scrape(url: str) -> Page:
    """One /metrics page as {(sample name, sorted labels): value}."""
    from prometheus_client.parser import text_string_to_metric_families

    with urllib.request.urlopen(url, timeout=5) as resp:
        text = resp.read().decode()
    out: Page = {}
    for fam in text_string_to_metric_families(text):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def value(page: Page, name: str) -> float:
    return sum(v for (n, _l), v in page.items() if n == name)


def buckets(page: Page, name: str) -> dict[float, float]:
    """Cumulative histogram buckets {le: count}."""
    out: dict[float, float] = {}
    for (n, labels), v in page.items():
        if n == name + "_bucket":
            le = dict(labels)["le"]
            out[math.inf if le in ("+Inf", "inf") else float(le)] = v
    return out


def quantile(cum: dict[float, float], q: float) -> float | None:
    """Upper-bound estimate of quantile q from cumulative buckets (like histogram_quantile)."""
    if not cum or max(cum.values()) <= 0:
        return None
    total = cum[max(cum)]
    prev_le, prev_c = 0.0, 0.0
    for le in sorted(cum):
        c = cum[le]
        if c >= q * total:
            if math.isinf(le):
                return prev_le
            if c == prev_c:
                return le
            return prev_le + (le - prev_le) * (q * total - prev_c) / (c - prev_c)
        prev_le, prev_c = le, c
    return None


def diff_buckets(a: dict[float, float], b: dict[float, float]) -> dict[float, float]:
    return {le: b[le] - a.get(le, 0.0) for le in b}


def merge_buckets(parts: list[dict[float, float]]) -> dict[float, float]:
    out: dict[float, float] = {}
    for part in parts:
        for le, c in part.items():
            out[le] = out.get(le, 0.0) + c
    return out
