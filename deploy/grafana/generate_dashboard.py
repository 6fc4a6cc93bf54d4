"""Generate deploy/grafana/dashboards/cerebra.json (the dashboard as code) and its copy for Kubernetes,
deploy/k8s/base/grafana/cerebra.json.

Run `python deploy/grafana/generate_dashboard.py` after editing; a test checks the JSON is up to date.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

OUT = Path(__file__).parent / "dashboards" / "cerebra.json"
K8S_COPY = Path(__file__).parents[1] / "k8s" / "base" / "grafana" / "cerebra.json"
DS = {"type": "prometheus", "uid": "prometheus"}


def target(expr: str, legend: str, ref: str) -> dict:
    return {"datasource": DS, "expr": expr, "legendFormat": legend, "refId": ref, "range": True}


def panel(pid: int, title: str, exprs: list[tuple[str, str]], x: int, y: int, unit: str,
          w: int = 12, h: int = 8, kind: str = "timeseries", stack: bool = False, description: str = "") -> dict:
    custom: dict = {"lineWidth": 1, "fillOpacity": 30 if stack else 10, "showPoints": "never"}
    if stack:
        custom["stacking"] = {"mode": "normal", "group": "A"}
    p: dict[str, Any] = {
        "id": pid, "type": kind, "title": title, "description": description, "datasource": DS,
        "gridPos": {"x": x, "y": y, "w": w, "h": h},
        "targets": [target(e, leg, chr(ord("A") + i)) for i, (e, leg) in enumerate(exprs)],
        "fieldConfig": {"defaults": {"unit": unit}, "overrides": []},
        "options": {"legend": {"displayMode": "list", "placement": "bottom", "showLegend": True},
                    "tooltip": {"mode": "multi", "sort": "none"}},
    }
    if kind == "timeseries":
        p["fieldConfig"]["defaults"]["custom"] = custom
    else:
        p["options"] = {"reduceOptions": {"calcs": ["lastNotNull"], "fields": "", "values": False},
                        "colorMode": "value", "graphMode": "area", "textMode": "auto"}
    return p


def q(quantile: float, metric: str, by: str = "") -> str:
    group = f"le{', ' + by if by else ''}"
    return f"histogram_quantile({quantile}, sum by ({group}) (rate({metric}_bucket[$__rate_interval])))"


def q_seen(quantile: float, metric: str, by: str) -> str:
    """A quantile only where requests happened in the window: without any, "no data" rather than NaN
    (histogram_quantile of all-zero rates is NaN)."""
    seen = f"sum by ({by}) (rate({metric}_count[$__rate_interval])) > 0"
    return f"{q(quantile, metric, by)} and on ({by}) ({seen})"


def or_zero(expr: str) -> str:
    """A sum that shows 0, not "no data", before the first event (and when no series exists at all)."""
    return f"{expr} or vector(0)"


def share(part: str, whole: str, by: str = "") -> str:
    """part / whole per `by` labels, 0 (not NaN) when the whole is 0 and when no `part` series exists yet."""
    grp = f" by ({by})" if by else ""
    num, den = f"sum{grp} (rate({part}[$__rate_interval]))", f"sum{grp} (rate({whole}[$__rate_interval]))"
    return f"({num} or 0 * {den}) / clamp_min({den}, 1e-9)"


def dashboard() -> dict:
    tick = "cerebra_cerebellum_tick_period_seconds"
    brain = "cerebra_brain_request_latency_seconds"
    dur = "cerebra_cerebellum_task_duration_seconds"
    panels = [
        panel(1, "Targets up", [('up{job=~"sim|brain|cerebellum|gateway"}', "{{job}}")], 0, 0, "none",
              w=6, h=4, kind="stat"),
        panel(2, "Collisions (last hour)", [(or_zero("sum(increase(cerebra_sim_collisions_total[1h]))"), "collisions")],
              6, 0, "none", w=6, h=4, kind="stat"),
        panel(3, "Instructions (last hour)",
              [(or_zero("sum(increase(cerebra_gateway_instructions_total[1h]))"), "instructions")],
              12, 0, "none", w=6, h=4, kind="stat"),
        panel(4, "Sim real-time factor", [("cerebra_sim_real_time_factor", "{{instance}}")], 18, 0, "none",
              w=6, h=4, kind="stat"),
        panel(5, "Control tick period", [
            (q(0.5, tick), "p50"), (q(0.99, tick), "p99"),
            (f"{q(0.99, tick)} - {q(0.5, tick)}", "jitter (p99 - p50)"),
        ], 0, 4, "s", description="Nominal 100 ms at 10 Hz; an overrun is a period above 150 ms."),
        panel(6, "Control tick compute time and overruns", [
            (q(0.95, "cerebra_cerebellum_tick_compute_seconds"), "compute p95"),
            ("sum(rate(cerebra_cerebellum_tick_overruns_total[$__rate_interval]))", "overruns / s"),
        ], 12, 4, "s"),
        panel(7, "Decisions by source", [
            ("sum by (source) (rate(cerebra_cerebellum_decisions_total[$__rate_interval]))", "{{source}}"),
        ], 0, 12, "ops", stack=True, description="stop / hard_avoid / safety_slowdown / brain / fallback per second."),
        panel(8, "Brain latency percentiles per backend", [
            (q_seen(0.5, brain, "backend"), "{{backend}} p50"), (q_seen(0.95, brain, "backend"), "{{backend}} p95"),
            (q_seen(0.99, brain, "backend"), "{{backend}} p99"),
        ], 12, 12, "s", description="Only while requests are served: no /act in the window shows no data."),
        panel(9, "Brain error rate per backend", [
            (share('cerebra_brain_requests_total{status=~"5.."}', "cerebra_brain_requests_total", "backend"),
             "{{backend}} 5xx share"),
            ("sum by (reason) (rate(cerebra_cerebellum_brain_failures_total[$__rate_interval]))"
             " / scalar(clamp_min(sum(rate(cerebra_cerebellum_brain_requests_total[$__rate_interval])), 1e-9))",
             "cerebellum: {{reason}}"),
        ], 0, 20, "percentunit", description="Brain-side 5xx per backend and failures the cerebellum sees by reason."),
        panel(10, "Lidar front clearance", [("cerebra_cerebellum_front_clearance_meters", "front min")],
              12, 20, "m", description="Hard avoid below 0.40 m."),
        panel(11, "Sim real-time factor over time", [("cerebra_sim_real_time_factor", "{{instance}}")],
              0, 28, "none"),
        panel(12, "Collisions and instructions", [
            (or_zero("sum(increase(cerebra_sim_collisions_total[$__rate_interval]))"), "collisions"),
            (or_zero("sum(increase(cerebra_gateway_instructions_total[$__rate_interval]))"), "instructions"),
        ], 12, 28, "none"),
        panel(13, "Tasks by outcome", [
            ("sum by (outcome) (increase(cerebra_cerebellum_tasks_total[$__rate_interval]))", "{{outcome}}"),
            (or_zero("sum(cerebra_cerebellum_task_active)"), "running now"),
        ], 0, 36, "none", stack=True,
              description="Tasks (instructions) ended per interval: succeeded, failed (e.g. time limit), cancelled, "
                          "interrupted (a cerebellum restart)."),
        panel(14, "Task duration", [
            (f"sum by (outcome) (increase({dur}_sum[$__rate_interval]))"
             f" / clamp_min(sum by (outcome) (increase({dur}_count[$__rate_interval])), 1)", "{{outcome}} mean"),
            (or_zero("max(cerebra_cerebellum_task_elapsed_seconds)"), "current task elapsed"),
        ], 12, 36, "s", description="Mean loop-clock time from a task's first tick to its end, by outcome "
                                    "(0 = none ended in the interval), and how long the current task has run."),
        panel(15, "Sim frames rendered and sent per camera", [
            ("sum by (camera) (rate(cerebra_sim_frames_rendered_total[$__rate_interval]))", "rendered {{camera}}"),
            ("sum by (camera, subscriber) (rate(cerebra_sim_frames_sent_total[$__rate_interval]))",
             "sent {{camera}} to {{subscriber}}"),
        ], 0, 44, "ops", w=24, description="Frames on demand: the sim renders a camera only for a subscriber that "
              "needs it (the cerebellum before a brain request, a page while it is open), sent per subscriber kind."),
    ]
    return {
        "uid": "cerebra-overview", "title": "cerebra overview", "tags": ["cerebra"], "timezone": "browser",
        "schemaVersion": 39, "version": 1, "editable": False, "refresh": "5s", "graphTooltip": 1,
        "time": {"from": "now-15m", "to": "now"}, "templating": {"list": []}, "annotations": {"list": []},
        "panels": panels,
    }


def render() -> str:
    return json.dumps(dashboard(), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write the cerebra Grafana dashboard (from this code) to "
                                                 f"{OUT.relative_to(Path(__file__).parents[2])} and its Kubernetes copy.")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 when a file is out of date")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        stale = [str(p) for p in (OUT, K8S_COPY) if not p.exists() or p.read_text() != text]
        for p in stale:
            print(f"out of date: {p}", file=sys.stderr)
        return 1 if stale else 0
    for p in (OUT, K8S_COPY):
        p.write_text(text)
        print(f"wrote {p}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
