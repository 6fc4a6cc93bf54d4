"""deploy/alertmanager: the config loads in Alertmanager's own tool and routes every alert to the gateway."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
AM = ROOT / "deploy" / "alertmanager"


def compose(name: str = "docker-compose.yml") -> dict:
    return yaml.safe_load((ROOT / name).read_text())


def config() -> dict:
    return yaml.safe_load((AM / "alertmanager.yml").read_text())


def test_deploy_alertmanager_config_is_valid() -> None:
    exe = shutil.which("amtool")
    if exe is None:
        pytest.skip("amtool is not installed (Debian: apt-get install prometheus-alertmanager)")
    proc = subprocess.run([exe, "check-config", str(AM / "alertmanager.yml")], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "SUCCESS" in proc.stdout


def test_deploy_alertmanager_sends_every_alert_to_the_gateway_webhook() -> None:
    cfg = config()
    assert cfg["route"]["receiver"] == "gateway" and not cfg["route"].get("routes"), "one route: everything"
    [receiver] = cfg["receivers"]
    [hook] = receiver["webhook_configs"]
    # The gateway's port is the one compose runs it on.
    port = compose()["services"]["gateway"]["environment"]["GATEWAY_PORT"]
    assert hook["url"] == f"http://gateway:{port}/alerts/webhook"
    assert hook["send_resolved"] is True, "the gateway drops an alert when it resolves"
    auth = hook["http_config"]["authorization"]
    assert auth["type"] == "Bearer" and auth["credentials_file"] == "/alertmanager/gateway_token"
    assert "/alertmanager/gateway_token" in (AM / "start.sh").read_text()


def test_deploy_alertmanager_is_in_compose_and_prometheus_sends_to_it() -> None:
    svc = compose()["services"]["alertmanager"]
    assert svc["image"].startswith("prom/alertmanager:")
    assert svc["init"] is True and svc["healthcheck"]["test"][-1] == "http://127.0.0.1:9093/-/ready"
    assert svc["depends_on"] == {"gateway": {"condition": "service_healthy"}}
    assert svc["environment"] == {"GATEWAY_ALERTS_TOKEN": "${GATEWAY_ALERTS_TOKEN:-}"}   # never the write token
    assert "alerts-credential:/run/cerebra-alerts:ro" in svc["volumes"]
    assert "./deploy/alertmanager:/etc/alertmanager:ro" in svc["volumes"]
    assert svc["entrypoint"] == ["/bin/sh", "/etc/alertmanager/start.sh"]
    prom = yaml.safe_load((ROOT / "deploy" / "prometheus" / "prometheus.yml").read_text())
    [am] = prom["alerting"]["alertmanagers"]
    assert am["static_configs"] == [{"targets": ["alertmanager:9093"]}]
    # Machines without a registry build it from Debian's package, like Prometheus.
    ci = compose("tests/compose/docker-compose.ci.yml")["services"]["alertmanager"]
    assert ci["build"]["dockerfile"] == "deploy/alertmanager/Dockerfile"
    assert "prometheus-alertmanager" in (AM / "Dockerfile").read_text()
    # With Docker secrets Alertmanager still gets no gateway token: the webhook has its own credential.
    assert "alertmanager" not in compose("docker-compose.secrets.yml")["services"]


def _start_script(tmp_path: Path) -> tuple[Path, Path, Path, Path]:
    """start.sh with its fixed paths moved under tmp_path, and a stand-in `alertmanager` that echoes its args."""
    data, secrets, shared, bin_dir = tmp_path / "data", tmp_path / "secrets", tmp_path / "shared", tmp_path / "bin"
    for d in (data, secrets, shared, bin_dir):
        d.mkdir()
    text = ((AM / "start.sh").read_text().replace("/alertmanager/", f"{data}/")
            .replace("/run/secrets/", f"{secrets}/").replace("/run/cerebra-alerts/", f"{shared}/"))
    script = tmp_path / "start.sh"
    script.write_text(text)
    (bin_dir / "alertmanager").write_text('#!/bin/sh\necho "args: $*"; echo "env: ${GATEWAY_ALERTS_TOKEN:-unset}"\n')
    (bin_dir / "alertmanager").chmod(0o755)
    return script, data, secrets, shared


def test_deploy_alertmanager_start_writes_the_webhook_credential(tmp_path: Path) -> None:
    script, data, secrets, shared = _start_script(tmp_path)
    env = {"PATH": f"{tmp_path / 'bin'}:/usr/bin:/bin"}
    none = subprocess.run(["sh", str(script)], env=env, capture_output=True, text=True, timeout=10)
    assert none.returncode == 1 and "no webhook credential" in none.stderr    # never an empty credential
    (shared / "token").write_text("generated-by-the-gateway")
    out = subprocess.run(["sh", str(script), "--config.file=x"], env=env, capture_output=True, text=True, timeout=10)
    assert out.returncode == 0, out.stderr
    assert "args: --config.file=x" in out.stdout
    assert (data / "gateway_token").read_text() == "generated-by-the-gateway"
    assert (data / "gateway_token").stat().st_mode & 0o077 == 0, "readable by its owner only"
    out = subprocess.run(["sh", str(script)], env={**env, "GATEWAY_ALERTS_TOKEN": "tok"}, capture_output=True,
                         text=True, timeout=10)
    assert "env: unset" in out.stdout, "the credential stays out of its env"
    assert (data / "gateway_token").read_text() == "tok"
    (secrets / "gateway_alerts_token").write_text("from-secret")
    subprocess.run(["sh", str(script)], env=env, capture_output=True, text=True, timeout=10, check=True)
    assert (data / "gateway_token").read_text() == "from-secret"
