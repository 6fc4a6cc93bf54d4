"""deploy/grafana, checked statically (no Grafana here): provisioning, dashboard JSON, PromQL of every panel."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
GRAFANA = ROOT / "deploy" / "grafana"
DASHBOARD = GRAFANA / "dashboards" / "cerebra.json"


def dashboard() -> dict:
    return json.loads(DASHBOARD.read_text())


def compose_service(name: str) -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"][name]


def test_deploy_grafana_dashboard_json_is_generated_from_code() -> None:
    spec = importlib.util.spec_from_file_location("generate_dashboard", GRAFANA / "generate_dashboard.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert DASHBOARD.read_text() == mod.render(), "run: .venv/bin/python deploy/grafana/generate_dashboard.py"


def test_deploy_grafana_datasource_is_the_compose_prometheus() -> None:
    ds = yaml.safe_load((GRAFANA / "provisioning" / "datasources" / "prometheus.yml").read_text())
    assert ds["apiVersion"] == 1
    [prom] = ds["datasources"]
    assert prom["type"] == "prometheus" and prom["isDefault"] and prom["access"] == "proxy"
    assert prom["url"] == "http://prometheus:9090"  # the compose service name and port
    uids = {p["datasource"]["uid"] for p in dashboard()["panels"]}
    uids |= {t["datasource"]["uid"] for p in dashboard()["panels"] for t in p["targets"]}
    assert uids == {prom["uid"]}, "every panel must use the provisioned datasource"


def test_deploy_grafana_dashboard_provider_reads_the_mounted_folder() -> None:
    prov = yaml.safe_load((GRAFANA / "provisioning" / "dashboards" / "cerebra.yml").read_text())
    [provider] = prov["providers"]
    assert provider["type"] == "file"
    mounts = {v.split(":")[0]: v.split(":")[1] for v in compose_service("grafana")["volumes"]}
    assert mounts["./deploy/grafana/dashboards"] == provider["options"]["path"]
    assert mounts["./deploy/grafana/provisioning"] == "/etc/grafana/provisioning"
    home = compose_service("grafana")["environment"]["GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH"]
    assert home == f"{provider['options']['path']}/{DASHBOARD.name}"


def test_deploy_grafana_dashboard_shows_what_the_issue_asks_for() -> None:
    d = dashboard()
    assert d["uid"] and d["title"] and d["panels"]
    titles = " | ".join(p["title"].lower() for p in d["panels"])
    exprs = " ".join(t["expr"] for p in d["panels"] for t in p["targets"])
    for words in ("tick period", "decisions by source", "brain latency percentiles", "error rate per backend",
                  "front clearance", "real-time factor", "collisions", "instructions", "frames rendered and sent"):
        assert words in titles, f"no panel for {words!r}"
    assert "jitter" in json.dumps(d).lower()
    for metric in ("cerebra_cerebellum_tick_period_seconds_bucket", "cerebra_cerebellum_decisions_total",
                   "cerebra_brain_request_latency_seconds_bucket", "cerebra_brain_requests_total",
                   "cerebra_cerebellum_front_clearance_meters", "cerebra_sim_real_time_factor",
                   "cerebra_sim_collisions_total", "cerebra_gateway_instructions_total",
                   "cerebra_sim_frames_rendered_total", "cerebra_sim_frames_sent_total"):
        assert metric in exprs, metric


def test_deploy_grafana_panels_have_unique_ids_and_do_not_overlap() -> None:
    panels = dashboard()["panels"]
    assert len({p["id"] for p in panels}) == len(panels)
    cells: dict[tuple[int, int], str] = {}
    for p in panels:
        g = p["gridPos"]
        assert 0 <= g["x"] and g["x"] + g["w"] <= 24, p["title"]
        for x in range(g["x"], g["x"] + g["w"]):
            for y in range(g["y"], g["y"] + g["h"]):
                assert (x, y) not in cells, f"{p['title']!r} overlaps {cells[(x, y)]!r}"
                cells[(x, y)] = p["title"]


def test_deploy_grafana_every_panel_query_is_valid_promql(tmp_path: Path) -> None:
    exe = shutil.which("promtool")
    if exe is None:
        pytest.skip("promtool is not installed (Debian: apt-get install prometheus)")
    rules = [{"record": f"panel_{p['id']}_{t['refId']}", "expr": t["expr"].replace("$__rate_interval", "1m")}
             for p in dashboard()["panels"] for t in p["targets"]]
    path = tmp_path / "panels.yml"
    path.write_text(yaml.safe_dump({"groups": [{"name": "panels", "rules": rules}]}))
    proc = subprocess.run([exe, "check", "rules", str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_deploy_grafana_generator_help_prints_help_and_writes_nothing(tmp_path: Path) -> None:
    before = DASHBOARD.stat().st_mtime_ns
    proc = subprocess.run([sys.executable, str(GRAFANA / "generate_dashboard.py"), "--help"], capture_output=True,
                          text=True, timeout=30)
    assert proc.returncode == 0 and "usage:" in proc.stdout and "--check" in proc.stdout
    assert DASHBOARD.stat().st_mtime_ns == before and "wrote" not in proc.stderr
    check = subprocess.run([sys.executable, str(GRAFANA / "generate_dashboard.py"), "--check"], capture_output=True,
                           text=True, timeout=30)
    assert check.returncode == 0, check.stderr   # the committed JSON (and its k8s copy) are up to date


def test_deploy_grafana_brain_latency_is_no_data_not_nan_without_requests(tmp_path: Path) -> None:
    """Real Prometheus evaluation (promtool test rules): a backend that served requests and then none
    for the window has no latency sample, rather than NaN; while it serves, the quantile is there."""
    exe = shutil.which("promtool")
    if exe is None:
        pytest.skip("promtool is not installed (Debian: apt-get install prometheus)")
    [latency] = [p for p in dashboard()["panels"] if p["title"].startswith("Brain latency")]
    exprs = [t["expr"].replace("$__rate_interval", "1m") for t in latency["targets"]]
    assert len(exprs) == 3
    m = "cerebra_brain_request_latency_seconds"
    series = [{"series": f'{m}_bucket{{backend="rule",le="{le}"}}', "values": vals}
              for le, vals in (("0.1", "0+1x10 10x20"), ("+Inf", "0+1x10 10x20"))]
    series.append({"series": f'{m}_count{{backend="rule"}}', "values": "0+1x10 10x20"})
    tests = [{"interval": "1m", "input_series": series, "promql_expr_test": [
        *({"expr": e, "eval_time": "25m", "exp_samples": []} for e in exprs),           # idle for 15 min
        {"expr": exprs[0], "eval_time": "5m", "exp_samples": [{"labels": '{backend="rule"}', "value": 0.05}]},
    ]}]
    path = tmp_path / "latency_test.yml"
    path.write_text(yaml.safe_dump({"rule_files": [], "evaluation_interval": "1m", "tests": tests}))
    proc = subprocess.run([exe, "test", "rules", str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
