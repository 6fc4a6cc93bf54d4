"""docker-compose*.yml and the Dockerfiles, checked without a Docker engine (the running stack: tests/compose)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
APP = ("sim", "brain", "cerebellum", "gateway")
OVERRIDES = ("docker-compose.gpu.yml", "docker-compose.llm.yml", "docker-compose.secrets.yml",
             "docker-compose.arm.yml", "tests/compose/docker-compose.ci.yml")


def load(name: str) -> dict:
    return yaml.safe_load((ROOT / name).read_text())


def services() -> dict[str, dict]:
    return load("docker-compose.yml")["services"]


def test_compose_file_has_the_whole_stack() -> None:
    assert set(services()) == {*APP, "prometheus", "alertmanager", "grafana"}
    assert services()["prometheus"]["image"].startswith("prom/prometheus:")
    assert services()["alertmanager"]["image"].startswith("prom/alertmanager:")
    assert services()["grafana"]["image"].startswith("grafana/grafana:")


def test_compose_restart_policy_brings_back_a_service_that_dies() -> None:
    """unless-stopped: a crashed service is restarted; one an operator stopped stays stopped (deploy/README.md)."""
    for name, svc in services().items():
        assert svc.get("restart") == "unless-stopped", name
    readme = (ROOT / "deploy" / "README.md").read_text()
    assert "docker compose kill" in readme and "docker compose start" in readme


def test_compose_every_service_is_healthchecked_and_has_an_init() -> None:
    for name, svc in services().items():
        assert svc.get("init") is True, f"{name}: init: true, or `down` waits 10 s for a PID-1 python"
        hc = svc.get("healthcheck", {})
        assert hc.get("test") and hc.get("interval"), f"{name}: no healthcheck"
    # The gRPC services are probed on their metrics port's /readyz (NOT_SERVING until ready).
    # A tiny bash probe baked into the images (no Python start per probe).
    assert services()["sim"]["healthcheck"]["test"] == ["CMD", "cerebra-healthcheck", "9101", "/readyz"]
    assert services()["cerebellum"]["healthcheck"]["test"] == ["CMD", "cerebra-healthcheck", "9102", "/readyz"]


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
    # Defaults of the published ports (docs/CONTRACTS.md); the tests override them with ephemeral ones.
    assert services()["gateway"]["ports"] == ["${CEREBRA_GATEWAY_PUBLISH:-127.0.0.1:8080:8080}"]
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
    assert set(sec["secrets"]) == {"gateway_token", "cloud_api_key", "grafana_admin_password"}
    assert sec["services"]["gateway"]["secrets"] == ["gateway_token"]
    assert sec["services"]["grafana"]["secrets"] == ["grafana_admin_password"]


def test_compose_publishes_on_loopback_by_default_and_tells_the_gateway_where() -> None:
    """Nothing is published beyond this machine unless asked for; the gateway knows its mapping, so
    published beyond loopback it refuses to start without a token (cerebra.gateway.exposure)."""
    for name, svc in services().items():
        for mapping in svc.get("ports", []):
            default = mapping.split(":-", 1)[1].rstrip("}")
            assert default.startswith("127.0.0.1:"), f"{name} publishes {default} by default"
    gw = services()["gateway"]
    assert gw["environment"]["GATEWAY_PUBLISHED"] == gw["ports"][0]
    assert gw["environment"]["GATEWAY_ALLOW_NO_TOKEN"] == "${GATEWAY_ALLOW_NO_TOKEN:-false}"


def test_compose_grafana_has_no_default_password_and_the_webhook_its_own_credential() -> None:
    graf = services()["grafana"]
    assert graf["environment"]["GF_SECURITY_ADMIN_PASSWORD"] == "${GRAFANA_ADMIN_PASSWORD:-}"
    assert graf["entrypoint"] == ["/bin/sh", "/etc/grafana/start.sh"]
    am, gw = services()["alertmanager"], services()["gateway"]
    assert "GATEWAY_TOKEN" not in am["environment"]           # the write token never leaves the gateway
    assert "alerts-credential:/run/cerebra-alerts:ro" in am["volumes"]
    assert "alerts-credential:/run/cerebra-alerts" in gw["volumes"]
    assert gw["environment"]["GATEWAY_ALERTS_TOKEN_FILE"] == "/run/cerebra-alerts/token"
    assert "install -d -o cerebra -g cerebra -m 755 /run/cerebra-alerts" in (ROOT / "Dockerfile").read_text()
    start = (ROOT / "deploy" / "alertmanager" / "start.sh").read_text()
    assert "/run/cerebra-alerts/token" in start and "GATEWAY_TOKEN" not in start


@pytest.mark.parametrize("env,code,text", [({}, 2, "no admin password"),
                                           ({"GF_SECURITY_ADMIN_PASSWORD": "admin"}, 2, "admin/admin"),
                                           ({"GF_SECURITY_ADMIN_PASSWORD": "s3cret-pw"}, 127, "")])
def test_grafana_start_refuses_without_a_password(env: dict[str, str], code: int, text: str) -> None:
    """Without a password (or with admin) it exits 2 naming the setting; with one it hands over to /run.sh
    (absent here: exit 127)."""
    proc = subprocess.run(["sh", str(ROOT / "deploy" / "grafana" / "start.sh")], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin", **env}, timeout=10)
    assert proc.returncode == code, proc.stderr
    assert text in proc.stderr and ("GRAFANA_ADMIN_PASSWORD" in proc.stderr or not text)


def test_compose_overrides_gpu_and_model_servers() -> None:
    gpu = load("docker-compose.gpu.yml")["services"]["brain"]
    [dev] = gpu["deploy"]["resources"]["reservations"]["devices"]
    assert dev["driver"] == "nvidia" and dev["capabilities"] == ["gpu"]
    llm = load("docker-compose.llm.yml")["services"]["brain"]["environment"]
    assert llm["OLLAMA_URL"].startswith("${OLLAMA_URL:-") and llm["CLOUD_BASE_URL"].startswith("${CLOUD_BASE_URL")
    ci = load("tests/compose/docker-compose.ci.yml")["services"]
    assert ci["grafana"]["profiles"] == ["grafana"], "Grafana cannot be pulled on CI machines"
    assert ci["prometheus"]["build"]["dockerfile"] == "deploy/prometheus/Dockerfile"


def test_compose_arm_override_runs_the_arm_stack_like_cerebra_up() -> None:
    from cerebra.common.arm import ARM

    arm = load("docker-compose.arm.yml")["services"]
    assert set(arm) == {"sim", "brain", "cerebellum"}, "only settings change: the same images serve the arm"
    assert arm["sim"]["environment"]["SIM_SCENARIO"] == "${SIM_SCENARIO:-lift}" and "lift" in ARM.scenarios
    assert arm["brain"]["environment"] == {"LEROBOT_ROBOT": ARM.kind, "ADVERSARIAL_ROBOT": ARM.kind}
    # no brain unless asked for (cerebra up --scenario lift: backend none)
    assert arm["cerebellum"]["environment"]["CEREBELLUM_BRAIN_URL"] == "${CEREBELLUM_BRAIN_URL:-}"
    assert "docker-compose.arm.yml" in (ROOT / "deploy" / "README.md").read_text()


def test_the_sim_image_has_robosuite_without_its_pins_and_no_second_opencv() -> None:
    text = dockerfile().replace("\\\n", " ")
    step = next(ln for ln in text.splitlines() if ln.startswith('RUN if [ "$SERVICE" = sim ]'))
    assert "['optional-dependencies']['arm']" in step and "services/sim/pyproject.toml" in step
    assert "pip install -c constraints.txt --no-deps robosuite" in step
    assert "pip show opencv-python " in step and "exit 1" in step  # the build fails if opencv-python got in
    extras = tomllib.loads((ROOT / "services/sim/pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert "arm" in extras and not any(d.startswith("opencv-python") and "headless" not in d for d in extras["arm"])
    pins = (ROOT / "constraints.txt").read_text()
    assert re.search(r"^robosuite==", pins, re.M) and not re.search(r"^opencv-python==", pins, re.M)
    # before the code is copied: changing the code does not reinstall robosuite
    assert text.index("--no-deps robosuite") < text.index("COPY services/${SERVICE} services/${SERVICE}")
    # robosuite's numba cache is filled at build time, as root (the service user cannot write it): a fresh
    # container took a minute to compile before its first step or Reset
    warm = text.index("from cerebra.sim.arm.env import ArmEnv")
    assert text.index("pip install --no-deps --no-build-isolation services/common") < warm < text.index("USER ")


def test_compose_arm_override_combines_with_the_gpu_brain() -> None:
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose is not installed")
    files = ["-f", "docker-compose.yml", "-f", "docker-compose.gpu.yml", "-f", "docker-compose.arm.yml"]
    proc = subprocess.run([exe, *files, "config"], cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "HOME": "/tmp", "VLA_BACKEND": "lerobot"})
    assert proc.returncode == 0, proc.stderr
    brain = yaml.safe_load(proc.stdout)["services"]["brain"]
    assert brain["image"].startswith("cerebra/brain-full:") and brain["environment"]["LEROBOT_ROBOT"] == "arm"
    assert brain["environment"]["VLA_BACKEND"] == "lerobot"


def dockerfile() -> str:
    return (ROOT / "Dockerfile").read_text()


def test_compose_builds_every_service_from_the_one_dockerfile() -> None:
    assert not list((ROOT / "services").glob("*/Dockerfile*")), "one Dockerfile at the repo root, not one per service"
    for name in APP:
        build = services()[name]["build"]
        assert build["context"] == "." and "dockerfile" not in build and "target" not in build, name
        assert build["args"]["SERVICE"] == name
        assert build["args"]["BASE_IMAGE"] == "${CEREBRA_BASE_IMAGE:-python:3.12-slim}"
        assert build["args"]["EXTRA_CA_CERTS"] == "${EXTRA_CA_CERTS:-}"
    # Every service the Dockerfile knows has its probe, and it is the one compose runs.
    text = dockerfile().replace("\\\n", " ")
    for name in APP:
        m = re.search(rf"\b{name}\) probe=\"(\d+) (/\S+)\"", text)
        assert m, f"{name} missing from the Dockerfile's service table"
        assert services()[name]["healthcheck"]["test"] == ["CMD", "cerebra-healthcheck", m[1], m[2]]


def test_compose_dockerfile_is_cache_friendly_non_root_and_healthchecked() -> None:
    text = dockerfile()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert lines[0] == "ARG BASE_IMAGE=python:3.12-slim" and lines[1] == "FROM ${BASE_IMAGE}"
    assert len([ln for ln in lines if ln.startswith("FROM ")]) == 1, "one linear chain: the classic builder builds every stage"
    assert "EXTRA_CA_CERTS" in text and "update-ca-certificates" in text
    # Shared layers before the service is known; dependencies (pyproject + constraints.txt) before the code.
    service = text.index("\nARG SERVICE\n")
    assert text.index("update-ca-certificates") < text.index("python -m venv /opt/venv") < service
    deps = text.index("-c constraints.txt")
    assert service < text.index("COPY services/${SERVICE}/pyproject.toml") < deps < \
        text.index("COPY services/${SERVICE} services/${SERVICE}")
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and all(u not in ("root", "0") for u in users)
    assert 'CMD ["cerebra-healthcheck"]' in text
    assert lines[-1] == 'ENTRYPOINT ["/usr/local/bin/cerebra-entrypoint", "cerebra-service"]'
    assert "ln -s /opt/venv/bin/cerebra-${SERVICE} /usr/local/bin/cerebra-service" in text
    assert not re.search(r"(?i)^(ENV|ARG)\s+\S*(TOKEN|API_KEY|PASSWORD)", text, re.M), "no secrets in images"


def test_compose_brain_full_variant_is_the_same_dockerfile_with_extras() -> None:
    assert "args" in services()["brain"]["build"] and "EXTRAS" not in services()["brain"]["build"]["args"]
    gpu = load("docker-compose.gpu.yml")["services"]["brain"]
    assert gpu["image"].startswith("cerebra/brain-full:")
    assert gpu["build"]["args"]["EXTRAS"] == "model lerobot" and "dockerfile" not in gpu["build"]
    optional = tomllib.loads((ROOT / "services/brain/pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert {"model", "lerobot"} <= set(optional)
    assert "optional-dependencies" in dockerfile() and 'ARG EXTRAS=""' in dockerfile()


@pytest.mark.parametrize("override", [None, *OVERRIDES])
def test_compose_config_resolves(override: str | None) -> None:
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose is not installed")
    files = ["-f", "docker-compose.yml"] + (["-f", override] if override else [])
    proc = subprocess.run([exe, *files, "config", "-q"], cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "HOME": "/tmp"})
    assert proc.returncode == 0, proc.stderr


DOCKER_SCRIPTS = ROOT / "deploy" / "docker"


class _ProbeTarget:
    """A real HTTP server for the probe: 200 on /readyz, 503 on /health; the body leaves a moment after the
    headers (as a busy server's does), and every error the server meets while answering is recorded."""

    def __init__(self) -> None:
        import http.server
        import threading
        import time

        errors: list[BaseException | None] = []
        self.errors = errors

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                body = b'{"ready": true}\n'
                self.send_response({"/readyz": 200, "/health": 503}.get(self.path, 404))
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.flush()
                time.sleep(0.3)
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:
                pass

        class Server(http.server.ThreadingHTTPServer):
            def handle_error(self, request: object, client_address: object) -> None:
                errors.append(sys.exc_info()[1])

        self.server = Server(("127.0.0.1", 0), Handler)
        self.port = str(self.server.server_address[1])
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def _probe(*args: str) -> int:
    return subprocess.run([str(DOCKER_SCRIPTS / "cerebra-healthcheck"), *args], capture_output=True,
                          timeout=10).returncode


def test_compose_healthcheck_probe_answers_by_status_code() -> None:
    target = _ProbeTarget()
    try:
        assert _probe(target.port, "/readyz") == 0
        assert _probe(target.port, "/health") != 0  # 503: not ready
        assert _probe(target.port, "/missing") != 0
    finally:
        target.close()
    assert _probe(target.port, "/readyz") != 0  # nothing listens


def test_compose_healthcheck_probe_reads_the_whole_answer_before_closing() -> None:
    """A probe that hangs up after the status line resets the connection: the server's write of the rest fails
    (the ConnectionResetError tracebacks in the services' logs, ~30 a minute)."""
    target = _ProbeTarget()
    try:
        for _ in range(3):
            assert _probe(target.port, "/readyz") == 0
    finally:
        target.close()
    assert target.errors == []


def test_compose_healthcheck_probe_defaults_to_the_images_probe(tmp_path: Path) -> None:
    text = (DOCKER_SCRIPTS / "cerebra-healthcheck").read_text()
    assert "/etc/cerebra/probe" in text
    probe_file = tmp_path / "probe"
    target = _ProbeTarget()
    try:
        probe_file.write_text(f"{target.port} /readyz\n")
        script = tmp_path / "cerebra-healthcheck"
        script.write_text(text.replace("/etc/cerebra/probe", str(probe_file)))
        script.chmod(0o755)
        assert subprocess.run([str(script)], capture_output=True, timeout=10).returncode == 0
        probe_file.write_text(f"{target.port} /health\n")
        assert subprocess.run([str(script)], capture_output=True, timeout=10).returncode != 0
    finally:
        target.close()


def test_compose_entrypoint_turns_docker_secrets_into_env(tmp_path: Path) -> None:
    entry = DOCKER_SCRIPTS / "cerebra-entrypoint"
    secrets = tmp_path / "secrets"
    secrets.mkdir()
    (secrets / "gateway_token").write_text("s3cret")
    env = {"PATH": "/usr/bin:/bin", "CEREBRA_SECRETS_DIR": str(secrets)}
    out = subprocess.run([str(entry), "sh", "-c", 'echo "$GATEWAY_TOKEN"'], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "s3cret"
    out = subprocess.run([str(entry), "sh", "-c", 'echo "$GATEWAY_TOKEN"'], env={**env, "GATEWAY_TOKEN": "env"},
                         capture_output=True, text=True)
    assert out.stdout.strip() == "env", "a value from env wins over the secret file"
