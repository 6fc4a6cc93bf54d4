"""deploy/prometheus: the config and rules load in Prometheus's own tool, and every alert has unit tests."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
PROM = ROOT / "deploy" / "prometheus"
RULES = PROM / "rules" / "cerebra.yml"
RULE_TESTS = PROM / "tests" / "cerebra_test.yml"


def promtool(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("promtool")
    if exe is None:
        pytest.skip("promtool is not installed (Debian: apt-get install prometheus)")
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=120, cwd=PROM)


def alerts() -> list[dict]:
    return [r for g in yaml.safe_load(RULES.read_text())["groups"] for r in g["rules"] if "alert" in r]


def test_deploy_prometheus_config_is_valid() -> None:
    proc = promtool("check", "config", "prometheus.yml")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 rule files found" in proc.stdout + proc.stderr, "the rules must load from the config"


def test_deploy_prometheus_scrapes_all_four_services() -> None:
    config = yaml.safe_load((PROM / "prometheus.yml").read_text())
    targets = {j["job_name"]: [t for sc in j["static_configs"] for t in sc["targets"]] for j in config["scrape_configs"]}
    # Ports from docs/CONTRACTS.md: metrics on 9101/9102 for the gRPC services, the HTTP port for the others.
    assert targets["sim"] == ["sim:9101"] and targets["cerebellum"] == ["cerebellum:9102"]
    assert targets["brain"] == ["brain:8000"] and targets["gateway"] == ["gateway:8080"]


def test_deploy_prometheus_rules_pass_their_unit_tests() -> None:
    proc = promtool("test", "rules", str(RULE_TESTS))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "SUCCESS" in proc.stdout + proc.stderr


def test_deploy_prometheus_every_alert_has_a_firing_unit_test() -> None:
    tests = yaml.safe_load(RULE_TESTS.read_text())["tests"]
    fired = {a["alertname"] for t in tests for a in t.get("alert_rule_test", []) if a.get("exp_alerts")}
    names = {a["alert"] for a in alerts()}
    assert names == fired, f"alerts without a firing test: {sorted(names - fired)}"
    # The alerts operators asked for: loop overrun, brain failing or slow, stuck on fallback, collisions, a target down.
    assert {"CerebraControlLoopOverrunning", "CerebraBrainFailing", "CerebraBrainSlow", "CerebraStuckOnFallback",
            "CerebraSimCollision", "CerebraTargetDown"} <= names


def test_deploy_prometheus_alerts_say_what_and_how_bad() -> None:
    for a in alerts():
        assert a["labels"]["severity"] in ("warning", "critical"), a["alert"]
        assert a["annotations"].get("summary") and a["annotations"].get("description"), a["alert"]


def test_deploy_prometheus_rule_test_catches_a_broken_rule(tmp_path: Path) -> None:
    """The unit tests are not vacuous: a rule with a wrong threshold makes them fail."""
    broken = RULES.read_text().replace("> 0.05", "> 0.5")
    assert broken != RULES.read_text()
    (tmp_path / "rules").mkdir()
    (tmp_path / "rules" / "cerebra.yml").write_text(broken)
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "cerebra_test.yml").write_text(RULE_TESTS.read_text())
    proc = promtool("test", "rules", str(tmp_path / "tests" / "cerebra_test.yml"))
    assert proc.returncode != 0 and "CerebraControlLoopOverrunning" in proc.stdout + proc.stderr


def test_deploy_prometheus_rule_tests_feed_counters_the_way_services_export_them() -> None:
    """Services export each known label set at 0 from start-up: a counter's first sample is 0, then increments.
    (Only a series marked as born by a first event, '_' samples first, may start above 0.)"""
    tests = yaml.safe_load(RULE_TESTS.read_text())["tests"]
    for t in tests:
        for s in t["input_series"]:
            name = s["series"].split("{", 1)[0]
            if not name.endswith(("_total", "_count", "_bucket")):
                continue
            first = str(s["values"]).split()[0]
            assert first.startswith("_") or first.split("+")[0].split("x")[0] == "0", f"{t['name']}: {s['series']}"


def test_deploy_prometheus_stuck_on_fallback_fires_within_a_short_brain_outage() -> None:
    """A 150 s outage must be seen while it lasts: the rule's window plus its `for` stay well under that."""
    [rule] = [a for a in alerts() if a["alert"] == "CerebraStuckOnFallback"]
    assert rule["for"] == "1m" and "[1m]" in rule["expr"]
    assert 'source=~"brain|fallback"' in rule["expr"], "hard_avoid/safety_slowdown override brain and fallback alike"
