"""docker-compose*.yml and the Dockerfiles, checked without a Docker engine (the running stack: tests/compose)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
APP = ("sim", "brain", "cerebellum", "gateway")
OVERRIDES = ("docker-compose.gpu.yml", "docker-compose.llm.yml", "docker-compose.secrets.yml",
             "tests/compose/docker-compose.ci.yml")


def load(name: str) -> dict:
    return yaml.safe_load((ROOT / name).read_text())


def services() -> dict[str, dict]:
    return load("docker-compose.yml")["services"]


def test_compose_file_has_the_whole_stack() -> None:
    assert set(services()) == {*APP, "prometheus", "grafana"}
    assert services()["prometheus"]["image"].startswith("prom/prometheus:")
    assert services()["grafana"]["image"].startswith("grafana/grafana:")


def test_compose_every_service_is_healthchecked_and_has_an_init() -> None:
    for name, svc in services().items():
        assert svc.get("init") is True, f"{name}: init: true, or `down` waits 10 s for a PID-1 python"
        hc = svc.get("healthcheck", {})
        assert hc.get("test") and hc.get("interval"), f"{name}: no healthcheck"
    # The gRPC services are probed on their metrics port's /readyz (NOT_SERVING until ready).
    # A tiny bash probe baked into the images (no Python start per probe).
    assert services()["sim"]["healthcheck"]["test"] == ["CMD", "cerebra-healthcheck", "9101", "/readyz"]
    assert services()["cerebellum"]["healthcheck"]["test"] == ["CMD", "cerebra-healthcheck", "9102", "/readyz"]
    for name in APP:
        assert "cerebra-healthcheck" in (ROOT / "services" / name / "Dockerfile").read_text()


def test_compose_start_order_waits_for_health() -> None:
    deps = {name: svc.get("depends_on", {}) for name, svc in services().items()}
    assert set(deps["cerebellum"]) == {"sim", "brain"} and set(deps["gateway"]) == {"cerebellum"}
    assert "prometheus" in deps["grafana"]
    for name, d in deps.items():
        for target, cond in d.items():
            assert cond == {"condition": "service_healthy"}, f"{name} -> {target}"


def test_compose_only_gateway_prometheus_grafana_publish_ports() -> None:
    published = {name for name, svc in services().items() if svc.get("ports")}
    assert published == {"gateway", "prometheus", "grafana"}
    env = {name: svc.get("environment", {}) for name, svc in services().items()}
    # Defaults of the published ports (SPEC section 6); the tests override them with ephemeral ones.
    assert services()["gateway"]["ports"] == ["${CEREBRA_GATEWAY_PUBLISH:-8080:8080}"]
    assert env["cerebellum"]["CEREBELLUM_SIM_ADDR"] == "sim:50051"
    assert env["cerebellum"]["CEREBELLUM_BRAIN_URL"] == "http://brain:8000"
    assert env["gateway"]["GATEWAY_CEREBELLUM_ADDR"] == "cerebellum:50052"


def test_compose_secrets_come_from_env_or_docker_secrets() -> None:
    text = (ROOT / "docker-compose.yml").read_text()
    for key in ("GATEWAY_TOKEN", "CLOUD_API_KEY", "GF_SECURITY_ADMIN_PASSWORD"):
        for line in text.splitlines():
            if line.strip().startswith(f"{key}:"):
                assert "${" in line, f"{key} must come from env: {line.strip()}"
    sec = load("docker-compose.secrets.yml")
    assert set(sec["secrets"]) == {"gateway_token", "cloud_api_key"}
    assert sec["services"]["gateway"]["secrets"] == ["gateway_token"]


def test_compose_overrides_gpu_and_model_servers() -> None:
    gpu = load("docker-compose.gpu.yml")["services"]["brain"]
    [dev] = gpu["deploy"]["resources"]["reservations"]["devices"]
    assert dev["driver"] == "nvidia" and dev["capabilities"] == ["gpu"]
    llm = load("docker-compose.llm.yml")["services"]["brain"]["environment"]
    assert llm["OLLAMA_URL"].startswith("${OLLAMA_URL:-") and llm["CLOUD_BASE_URL"].startswith("${CLOUD_BASE_URL")
    ci = load("tests/compose/docker-compose.ci.yml")["services"]
    assert ci["grafana"]["profiles"] == ["grafana"], "Grafana cannot be pulled on CI machines"
    assert ci["prometheus"]["build"]["dockerfile"] == "deploy/prometheus/Dockerfile"


@pytest.mark.parametrize("svc", APP)
def test_compose_dockerfile_is_cache_friendly_non_root_and_healthchecked(svc: str) -> None:
    text = (ROOT / "services" / svc / "Dockerfile").read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert lines[0] == "ARG BASE_IMAGE=python:3.12-slim" and lines[1].startswith("FROM ${BASE_IMAGE}")
    assert "EXTRA_CA_CERTS" in text and "update-ca-certificates" in text
    # Dependencies (from pyproject + constraints.txt) are installed before the code is copied.
    deps = text.index("-c constraints.txt")
    code = text.index(f"COPY services/{svc} services/{svc}")
    assert text.index(f"COPY services/{svc}/pyproject.toml") < deps < code
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and all(u not in ("root", "0") for u in users)
    assert "HEALTHCHECK" in text and f'"cerebra-{svc}"]' in text
    assert not re.search(r"(?i)^(ENV|ARG)\s+\S*(TOKEN|API_KEY|PASSWORD)", text, re.M), "no secrets in images"


def test_compose_brain_image_is_light_and_full_is_its_own_dockerfile() -> None:
    light = (ROOT / "services" / "brain" / "Dockerfile").read_text()
    full = (ROOT / "services" / "brain" / "Dockerfile.full").read_text()
    assert re.findall(r"^FROM \S+ AS (\S+)", light, re.M)[-1] == "light"
    assert "torch" not in light.split("AS light")[1] and "optional-dependencies" not in light
    # The full file starts like the light one (shared cached layers), then adds the model extras.
    assert full[full.index("ARG BASE_IMAGE"):full.index("ENTRYPOINT")] == \
        light[light.index("ARG BASE_IMAGE"):light.index("ENTRYPOINT")]
    assert "optional-dependencies" in full and "'model', 'lerobot'" in full
    assert services()["brain"]["build"]["target"] == "light"
    gpu = load("docker-compose.gpu.yml")["services"]["brain"]["build"]
    assert gpu["dockerfile"] == "services/brain/Dockerfile.full"


@pytest.mark.parametrize("override", [None, *OVERRIDES])
def test_compose_config_resolves(override: str | None) -> None:
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose is not installed")
    files = ["-f", "docker-compose.yml"] + (["-f", override] if override else [])
    proc = subprocess.run([exe, *files, "config", "-q"], cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "HOME": "/tmp"})
    assert proc.returncode == 0, proc.stderr


def _baked_script(dockerfile: Path, target: str, tmp_path: Path) -> Path:
    """Run the Dockerfile's `RUN printf ... > target` step here and return the script it writes."""
    text = (ROOT / dockerfile).read_text().replace("\\\n", " ")
    [line] = [ln for ln in text.splitlines() if ln.startswith("RUN printf") and f"> {target}" in ln]
    out = tmp_path / Path(target).name
    cmd = line.removeprefix("RUN ").split(f"> {target}")[0] + f"> {out}"
    subprocess.run(["bash", "-c", cmd], check=True, timeout=10)
    out.chmod(0o755)
    return out


def test_compose_healthcheck_probe_answers_by_status_code(tmp_path: Path) -> None:
    import http.server
    import threading

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response({"/readyz": 200, "/health": 503}.get(self.path, 404))
            self.end_headers()

        def log_message(self, *args: object) -> None:
            pass

    probe = _baked_script(Path("services/sim/Dockerfile"), "/usr/local/bin/cerebra-healthcheck", tmp_path)
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    port = str(server.server_address[1])
    try:
        def rc(path: str, p: str = port) -> int:
            return subprocess.run([str(probe), p, path], capture_output=True, timeout=10).returncode
        assert rc("/readyz") == 0
        assert rc("/health") != 0  # 503: not ready
        assert rc("/missing") != 0
    finally:
        server.shutdown()
        server.server_close()
    assert subprocess.run([str(probe), port, "/readyz"], capture_output=True, timeout=10).returncode != 0  # closed


def test_compose_entrypoint_turns_docker_secrets_into_env(tmp_path: Path) -> None:
    entry = _baked_script(Path("services/gateway/Dockerfile"), "/usr/local/bin/cerebra-entrypoint", tmp_path)
    secrets = tmp_path / "secrets"
    secrets.mkdir()
    (secrets / "gateway_token").write_text("s3cret")
    script = entry.read_text().replace("/run/secrets/", f"{secrets}/")
    entry.write_text(script)
    env = {"PATH": "/usr/bin:/bin"}
    out = subprocess.run([str(entry), "sh", "-c", 'echo "$GATEWAY_TOKEN"'], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "s3cret"
    out = subprocess.run([str(entry), "sh", "-c", 'echo "$GATEWAY_TOKEN"'], env={**env, "GATEWAY_TOKEN": "env"},
                         capture_output=True, text=True)
    assert out.stdout.strip() == "env", "a value from env wins over the secret file"
