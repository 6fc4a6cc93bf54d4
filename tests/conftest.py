"""Repo-level test plumbing: the `--compose` option and the `stack` fixture of the integration suite.

The suite in tests/compose/ is written once against `stack`:
- without --compose (`make test`): `cerebra up` processes on ephemeral ports plus a real Prometheus
  (Debian's /usr/bin/prometheus) scraping them;
- with --compose (`make test-compose`): `docker compose up` of docker-compose.yml plus
  tests/compose/docker-compose.ci.yml, under a project name of its own, torn down (`down -v`) after.
Tests marked `compose` need a Docker engine and are skipped unless --compose is given.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from cerebra.common.polling import deadline_scale
from cerebra.common.polling import wait_until as _wait_until
from cerebra.common.procs import ServiceProcess

ROOT = Path(__file__).resolve().parents[1]
PROM_DIR = ROOT / "deploy" / "prometheus"
SERVICES = ("sim", "brain", "cerebellum", "gateway")
# In-network metrics endpoints (compose service names); local mode reads them from `cerebra up`'s state file.
COMPOSE_METRICS = {"sim": "http://sim:9101/metrics", "brain": "http://brain:8000/metrics",
                   "cerebellum": "http://cerebellum:9102/metrics", "gateway": "http://gateway:8080/metrics"}
# The line Prometheus logs once listening (its --web.listen-address port 0 -> the port it got).
PROMETHEUS_ANNOUNCE = re.compile(r'msg="Listening on" address=[^ ]*:(?P<http>\d+)')
# How long the brain stays dead in the kill test before `cerebra up` restarts it (local mode).
BRAIN_OUTAGE_S = 12.0


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--compose", action="store_true", default=False,
                     help="run the stack suite against `docker compose up` (needs a Docker engine) "
                          "instead of `cerebra up` processes, and run the compose-only tests")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "compose: needs a Docker engine; runs only with --compose")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--compose"):
        # The first test also pays for `docker compose build` (cold: ~10 min on 2 cores).
        for item in items:
            item.add_marker(pytest.mark.timeout(3600))
        return
    skip = pytest.mark.skip(reason="needs a Docker engine: run with --compose (make test-compose)")
    for item in items:
        if item.get_closest_marker("compose") is not None:
            item.add_marker(skip)


def wait_until[T](fn: Callable[[], T], timeout_s: float, what: str, interval_s: float = 0.25) -> T:
    """Poll `fn` until truthy; exceptions from `fn` count as "not yet" (services still starting). The deadline
    is scaled by CEREBRA_TEST_TIMEOUT_SCALE (a loaded machine)."""
    return _wait_until(fn, timeout_s * deadline_scale(), what, interval_s, swallow=True)


def http_json(method: str, url: str, body: dict | None = None, timeout_s: float = 5.0) -> tuple[int, Any]:
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as resp:
            return resp.status, json.loads(resp.read() or b"null")
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read() or b"null")


def http_text(url: str, timeout_s: float = 5.0) -> str:
    with urllib.request.urlopen(url, timeout=timeout_s) as resp:
        return resp.read().decode()


class Stack:
    """What the suite needs from a running stack, whichever way it was started."""

    mode = "?"
    gateway_url = ""
    prometheus_url = ""
    sim_addr = ""  # gRPC, for Reset and ground truth (tests only; the brain and cerebellum never see it)
    brain_outage_s = BRAIN_OUTAGE_S

    def scrape(self, service: str) -> str:
        """The service's /metrics text, read the way Prometheus reads it."""
        raise NotImplementedError

    def kill_brain(self) -> None:
        """SIGKILL the brain (a crash, not a graceful stop)."""
        raise NotImplementedError

    def revive_brain(self) -> None:
        """Bring the brain back on the same address and wait until it is healthy."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def prom_get(self, path: str) -> tuple[int, Any]:
        return http_json("GET", self.prometheus_url + path)

    def prom_query(self, expr: str) -> list[dict]:
        url = f"{self.prometheus_url}/api/v1/query?" + urllib.parse.urlencode({"query": expr})
        status, body = http_json("GET", url)
        assert status == 200 and body["status"] == "success", f"Prometheus query {expr!r} failed: {body}"
        return body["data"]["result"]

    def logs(self) -> str:
        return ""

    # Helpers for the tests (test modules cannot import conftest under --import-mode=importlib).
    wait_until = staticmethod(wait_until)

    def get(self, path: str) -> tuple[int, Any]:
        return http_json("GET", self.gateway_url + path)

    def post(self, path: str, body: dict | None = None) -> tuple[int, Any]:
        return http_json("POST", self.gateway_url + path, body)


class LocalStack(Stack):
    """`cerebra up` on ephemeral ports plus a Debian Prometheus scraping it."""

    mode = "local"

    def __init__(self, workdir: Path, env: dict[str, str]) -> None:
        self.workdir = workdir
        self.state_file = workdir / "up-state.json"
        self.up_log = open(workdir / "cerebra-up.log", "w")
        cerebra = Path(sys.executable).with_name("cerebra")
        argv = [str(cerebra), "up", "--state-file", str(self.state_file), "--restart-backoff", str(BRAIN_OUTAGE_S),
                "--scenario", "stage1", "--seed", "0", *env_flags(env)]
        for flag in ("--sim-port", "--sim-metrics-port", "--brain-port", "--cerebellum-port",
                     "--cerebellum-metrics-port", "--gateway-port"):
            argv += [flag, "0"]
        # The one launcher: its own session, the parent-death signal, its output into cerebra-up.log.
        self.up = ServiceProcess("up", argv, log=self.up_log).start()
        self.prom: ServiceProcess | None = None
        try:
            state = wait_until(self._state, 180, "`cerebra up` to report every service healthy")
            self.gateway_url = state["gateway_url"]
            self.sim_addr = state["services"]["sim"]["urls"]["grpc"]
            self.metrics_urls = {name: s["urls"]["metrics"] for name, s in state["services"].items()}
            self._start_prometheus()
        except BaseException:
            self.close()
            raise

    def _state(self) -> dict | None:
        if not self.up.alive():
            raise RuntimeError(f"`cerebra up` exited with {self.up.returncode()}:\n{self.logs()}")
        if not self.state_file.exists():
            return None
        state = json.loads(self.state_file.read_text())
        return state if all(s["alive"] for s in state["services"].values()) else None

    def _start_prometheus(self) -> None:
        binary = shutil.which("prometheus") or "/usr/bin/prometheus"
        if not os.path.exists(binary):
            pytest.skip("prometheus is not installed (Debian: apt-get install prometheus)")
        config = local_prometheus_config(self.metrics_urls)
        (self.workdir / "prometheus.yml").write_text(yaml.safe_dump(config))
        self.prom_log = open(self.workdir / "prometheus.log", "w")
        self.prom = ServiceProcess(
            "prometheus", [binary, f"--config.file={self.workdir / 'prometheus.yml'}",
                           f"--storage.tsdb.path={self.workdir / 'tsdb'}", "--web.listen-address=127.0.0.1:0"],
            log=self.prom_log, announce=PROMETHEUS_ANNOUNCE).start()
        self.prometheus_url = f"http://127.0.0.1:{self.prom.wait_ports(30)['http']}"   # port 0, read back
        wait_until(lambda: http_text(f"{self.prometheus_url}/-/ready", 1), 30, "Prometheus to be ready")

    def scrape(self, service: str) -> str:
        return http_text(self.metrics_urls[service])

    def _brain(self) -> dict:
        return json.loads(self.state_file.read_text())["services"]["brain"]

    def kill_brain(self) -> None:
        self.killed_pid = self._brain()["pid"]
        os.kill(self.killed_pid, signal.SIGKILL)

    def revive_brain(self) -> None:
        # `cerebra up` restarts a dead child after --restart-backoff on the same port.
        def back() -> bool:
            b = self._brain()
            return b["alive"] and b["pid"] != self.killed_pid and b["restarts"] >= 1
        wait_until(back, BRAIN_OUTAGE_S + 60, "`cerebra up` to restart the brain")

    def logs(self) -> str:
        try:
            return (self.workdir / "cerebra-up.log").read_text()[-6000:]
        except OSError:
            return ""

    def close(self) -> None:
        for proc in (self.prom, self.up):
            if proc is not None:
                proc.stop(30)   # SIGTERM to its process group, SIGKILL after 30 s
        self.up_log.close()


def env_flags(env: dict[str, str]) -> list[str]:
    """Stack settings shared by both modes, as `cerebra up` flags."""
    flags = []
    if env.get("CEREBELLUM_BRAIN_HZ"):
        flags += ["--brain-hz", env["CEREBELLUM_BRAIN_HZ"]]
    return flags


def local_prometheus_config(metrics_urls: dict[str, str]) -> dict:
    """deploy/prometheus/prometheus.yml with the local processes as targets and a 1 s scrape interval."""
    config = yaml.safe_load((PROM_DIR / "prometheus.yml").read_text())
    config["global"]["scrape_interval"] = "1s"
    config["global"]["evaluation_interval"] = "1s"
    config["rule_files"] = [str(PROM_DIR / "rules" / "*.yml")]
    jobs = []
    for job in config["scrape_configs"]:
        if job["job_name"] in metrics_urls:
            url = urllib.parse.urlsplit(metrics_urls[job["job_name"]])
            job = {**job, "metrics_path": url.path, "static_configs": [{"targets": [url.netloc]}]}
        elif job["job_name"] != "prometheus":
            continue
        jobs.append(job)
    config["scrape_configs"] = jobs
    return config


def compose_command() -> list[str]:
    """`docker compose` (v2 plugin) when it works, else `docker-compose` (v1.29 or compose-go's v2 binary)."""
    if shutil.which("docker"):
        probe = subprocess.run(["docker", "compose", "version"], capture_output=True, text=True)
        if probe.returncode == 0:
            return ["docker", "compose"]
    exe = os.environ.get("COMPOSE_BIN") or shutil.which("docker-compose")
    if exe:
        return [exe]
    pytest.fail("no Docker Compose found: install the compose plugin or docker-compose (COMPOSE_BIN=path)")


class ComposeStack(Stack):
    """`docker compose up` of the user's file plus the CI override, on ephemeral host ports."""

    mode = "compose"
    FILES = ("docker-compose.yml", "tests/compose/docker-compose.ci.yml")

    def __init__(self, env: dict[str, str]) -> None:
        self.project = f"cerebra-test-{os.getpid()}"
        self.cmd = [*compose_command(), "--project-name", self.project, "--project-directory", str(ROOT)]
        for f in self.FILES:
            self.cmd += ["-f", str(ROOT / f)]
        self.env = {**os.environ, **env,
                    "CEREBRA_GATEWAY_PUBLISH": "127.0.0.1::8080", "CEREBRA_PROMETHEUS_PUBLISH": "127.0.0.1::9090",
                    "CEREBRA_SIM_PUBLISH": "127.0.0.1::50051"}
        self.timings: dict[str, float] = {}
        t0 = time.monotonic()
        self.compose("build", timeout_s=3600)
        self.timings["build_s"] = time.monotonic() - t0
        try:
            t0 = time.monotonic()
            self.compose("up", "-d", "--no-build", timeout_s=600)
            wait_until(self._all_healthy, 240, "every container healthy")
            self.timings["up_healthy_s"] = time.monotonic() - t0
            self.gateway_url = "http://" + self.port("gateway", 8080)
            self.prometheus_url = "http://" + self.port("prometheus", 9090)
            self.sim_addr = self.port("sim", 50051)
        except BaseException:
            print(self.logs(), file=sys.stderr)
            self.close()
            raise

    def compose(self, *args: str, timeout_s: float = 120, check: bool = True) -> subprocess.CompletedProcess:
        proc = subprocess.run([*self.cmd, *args], env=self.env, capture_output=True, text=True, timeout=timeout_s)
        if check and proc.returncode != 0:
            raise RuntimeError(f"compose {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n"
                               f"{proc.stderr[-4000:]}")
        return proc

    def container_ids(self) -> dict[str, str]:
        out = subprocess.run(["docker", "ps", "-a", "--filter", f"label=com.docker.compose.project={self.project}",
                              "--format", '{{.ID}} {{.Label "com.docker.compose.service"}}'],
                             capture_output=True, text=True, check=True).stdout
        return {svc: cid for cid, svc in (line.split() for line in out.splitlines() if line.strip())}

    def inspect(self) -> list[dict]:
        ids = list(self.container_ids().values())
        if not ids:
            return []
        return json.loads(subprocess.run(["docker", "inspect", *ids], capture_output=True, text=True,
                                         check=True).stdout)

    def health(self) -> dict[str, str]:
        out = {}
        for c in self.inspect():
            svc = c["Config"]["Labels"]["com.docker.compose.service"]
            state = c["State"]
            out[svc] = state.get("Health", {}).get("Status", state["Status"])
        return out

    def _all_healthy(self) -> bool:
        health = self.health()
        exited = [s for s, h in health.items() if h in ("exited", "dead")]
        if exited:
            raise RuntimeError(f"containers exited: {exited}")
        return bool(health) and all(h == "healthy" for h in health.values())

    def port(self, service: str, container_port: int) -> str:
        out = self.compose("port", service, str(container_port)).stdout.strip().splitlines()[-1]
        host, port = out.rsplit(":", 1)
        return f"{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}"

    def scrape(self, service: str) -> str:
        # Through Prometheus's own container, on the internal network (metrics ports are not published).
        return self.compose("exec", "-T", "prometheus", "wget", "-q", "-O", "-", COMPOSE_METRICS[service]).stdout

    def kill_brain(self) -> None:
        self.compose("kill", "brain")

    def revive_brain(self) -> None:
        self.compose("start", "brain")
        wait_until(lambda: self.health().get("brain") == "healthy", 120, "the brain container healthy again")

    def logs(self) -> str:
        return self.compose("logs", "--no-color", "--tail", "40", check=False).stdout

    def close(self) -> None:
        t0 = time.monotonic()
        self.compose("down", "--volumes", "--remove-orphans", "--timeout", "10", timeout_s=300, check=False)
        self.timings["down_s"] = time.monotonic() - t0
        print(f"compose timings (s): {self.timings}", file=sys.stderr)
        left = self.container_ids()
        assert not left, f"`down` left containers behind: {left}"


def stack_env() -> dict[str, str]:
    """Settings both modes run the suite with (env of docker compose, flags of `cerebra up`)."""
    return {"CEREBELLUM_BRAIN_HZ": os.environ.get("CEREBRA_TEST_BRAIN_HZ", "1")}


@pytest.fixture(scope="session")
def stack(request: pytest.FixtureRequest) -> Iterator[Stack]:
    compose = request.config.getoption("--compose")
    workdir = Path(tempfile.mkdtemp(prefix="cerebra-stack-"))
    s: Stack = ComposeStack(stack_env()) if compose else LocalStack(workdir, stack_env())
    try:
        yield s
    finally:
        s.close()
        shutil.rmtree(workdir, ignore_errors=True)
