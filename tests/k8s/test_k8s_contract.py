"""The manifests speak the services' language: every env name a container sets is one its
service reads, the values pass the service's own settings validation, container ports are the
ports the service binds, addresses point at Services and ports that exist, and every probe
path answers on a real, running process wired up the way the pod wires it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SERVICES = ("sim", "brain", "cerebellum", "gateway")
# Env read by libraries inside the images rather than by our settings classes.
LIBRARY_ENV = {
    "HOME", "USER", "TMPDIR", "XDG_CACHE_HOME", "PYTHONUNBUFFERED", "LOG_LEVEL",
    "MPLCONFIGDIR",  # matplotlib
    "MUJOCO_GL",  # mujoco's GL backend (sim also has SIM_GL)
    "HF_HOME", "HF_TOKEN", "HF_HUB_OFFLINE",  # huggingface_hub
}

# Runs in a subprocess: the services' settings classes are the truth, and importing them
# here would mix four services into the test process.
_TRUTH = r"""
import importlib, json, os, sys
from pathlib import Path
from pydantic import AliasChoices
from pydantic_settings import BaseSettings

root = Path(sys.argv[1])
out = {}
for svc in sys.argv[2:]:
    pkg = root / "services" / svc / "src" / "cerebra" / svc
    classes = []
    for f in sorted(pkg.glob("*.py")):
        if "BaseSettings" not in f.read_text():
            continue
        mod = importlib.import_module(f"cerebra.{svc}.{f.stem}")
        classes += [c for c in vars(mod).values() if isinstance(c, type) and issubclass(c, BaseSettings)
                    and c.__module__ == mod.__name__]
    assert len(classes) == 1, f"{svc}: expected one settings class, found {classes}"
    cls = classes[0]
    prefix = cls.model_config.get("env_prefix", "") or ""
    fields = {}
    for name, info in cls.model_fields.items():
        alias = info.validation_alias
        if isinstance(alias, str):
            envs = [alias]
        elif isinstance(alias, AliasChoices):
            envs = [c for c in alias.choices if isinstance(c, str) and c.upper() == c]
        else:
            envs = [prefix + name]
        default = info.default if isinstance(info.default, (str, int, float, bool)) else None
        fields[name] = {"env": [e.upper() for e in envs], "default": default}
    out[svc] = {"class": f"{cls.__module__}.{cls.__name__}", "fields": fields}
print(json.dumps(out))
"""

# Runs in a subprocess: build each settings class from exactly the env a container gets.
_VALIDATE = r"""
import importlib, json, os, sys
from pydantic import ValidationError
jobs = json.load(sys.stdin)
errors = []
for job in jobs:
    mod_name, cls_name = job["class"].rsplit(".", 1)
    cls = getattr(importlib.import_module(mod_name), cls_name)
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(job["env"])
    try:
        cls()
    except ValidationError as err:
        errors.append(f"{job['where']}: " + "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors()))
    finally:
        os.environ.clear()
        os.environ.update(saved)
print(json.dumps(errors))
"""


@pytest.fixture(scope="module")
def truth() -> dict:
    proc = subprocess.run([sys.executable, "-c", _TRUTH, str(ROOT), *SERVICES], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, f"could not read the services' settings classes:\n{proc.stderr}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def env_names(truth: dict, svc: str) -> dict[str, str]:
    """Env name -> settings field, for every env the service's settings read."""
    return {e: name for name, f in truth[svc]["fields"].items() for e in f["env"]}


def service_containers(docs: list[dict]):
    """(workload, pod spec, container, service name) for our four services' containers."""
    for w in docs:
        if w["kind"] not in {"Deployment", "StatefulSet"}:
            continue
        pod = w["spec"]["template"]["spec"]
        for c in pod["containers"]:
            if c["name"] in SERVICES:
                yield w, pod, c, c["name"]


def plain_env(c: dict, secrets: dict[str, str] | None = None) -> dict[str, str]:
    """A container's env as the process sees it; Secret refs get a stand-in value."""
    out = {}
    for e in c.get("env", []):
        if "value" in e:
            out[e["name"]] = e["value"]
        else:
            ref = e.get("valueFrom", {}).get("secretKeyRef", {})
            out[e["name"]] = (secrets or {}).get(ref.get("key", ""), "secret-from-k8s")
    return out


def effective(truth: dict, svc: str, env: dict[str, str], field: str):
    """The value a setting takes in the container: its env (any alias) or the default."""
    f = truth[svc]["fields"][field]
    for name in f["env"]:
        if name in env:
            return env[name]
    return f["default"]


def port_fields(truth: dict, svc: str) -> list[str]:
    return [n for n in truth[svc]["fields"] if n == "port" or n.endswith("_port")]


def test_k8s_env_names_are_ones_the_services_read(overlay, truth):
    name, docs = overlay
    found = set()
    for w, _pod, c, svc in service_containers(docs):
        found.add(svc)
        known = env_names(truth, svc)
        for e in c.get("env", []):
            assert e["name"] in known or e["name"] in LIBRARY_ENV, (
                f"{name}: {w['metadata']['name']}/{c['name']} sets {e['name']}, which {truth[svc]['class']} does not read "
                f"(it reads {sorted(known)})")
    assert found == set(SERVICES), f"{name}: missing containers for {set(SERVICES) - found}"


def test_k8s_env_values_pass_the_services_own_validation(overlay, truth):
    name, docs = overlay
    jobs = [{"class": truth[svc]["class"], "env": plain_env(c),
             "where": f"{name}: {w['metadata']['name']}/{c['name']}"} for w, _pod, c, svc in service_containers(docs)]
    proc = subprocess.run([sys.executable, "-c", _VALIDATE], input=json.dumps(jobs), capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    errors = json.loads(proc.stdout.strip().splitlines()[-1])
    assert not errors, "\n".join(errors)


def test_k8s_container_ports_are_the_ports_the_services_bind(overlay, truth):
    name, docs = overlay
    for w, _pod, c, svc in service_containers(docs):
        env = plain_env(c)
        bound = {int(effective(truth, svc, env, f)) for f in port_fields(truth, svc)}
        declared = {p["containerPort"] for p in c.get("ports", [])}
        assert bound == declared, f"{name}: {w['metadata']['name']}/{c['name']} declares {declared}, binds {bound}"


def _service_for(docs: list[dict], host: str) -> tuple[dict, str | None]:
    """The Service a host name means (`brain`, `robot-0.robot` = pod robot-0 of headless `robot`)."""
    parts = host.split(".")
    pod_name = None
    if len(parts) >= 2 and parts[1] in {d["metadata"]["name"] for d in docs if d["kind"] == "Service"}:
        pod_name, svc_name = parts[0], parts[1]
    else:
        svc_name = parts[0]
    hits = [d for d in docs if d["kind"] == "Service" and d["metadata"]["name"] == svc_name]
    assert hits, f"no Service named {svc_name!r} for host {host!r}"
    return hits[0], pod_name


def resolve(docs: list[dict], host: str, port: int, same_pod: dict | None = None) -> tuple[str, int]:
    """(container name, containerPort) that host:port reaches, following Services like kube-proxy."""
    if host in {"127.0.0.1", "localhost"}:
        assert same_pod is not None, f"{host}:{port} used outside a pod"
        for c in same_pod["containers"]:
            if any(p["containerPort"] == port for p in c.get("ports", [])):
                return c["name"], port
        raise AssertionError(f"nothing in the pod listens on {port}")
    svc, pod_name = _service_for(docs, host)
    sp = [p for p in svc["spec"]["ports"] if p["port"] == port]
    assert sp, f"Service {svc['metadata']['name']} has no port {port}"
    target = sp[0].get("targetPort", port)
    sel = svc["spec"]["selector"]
    for w in docs:
        if w["kind"] not in {"Deployment", "StatefulSet"}:
            continue
        tmpl = w["spec"]["template"]
        if not all(tmpl["metadata"]["labels"].get(k) == v for k, v in sel.items()):
            continue
        if pod_name is not None:
            assert w["kind"] == "StatefulSet" and svc["spec"].get("clusterIP") == "None", f"{host}: not a headless pod name"
            assert w["spec"]["serviceName"] == svc["metadata"]["name"], f"{host}: pod DNS needs serviceName"
            index = int(pod_name.rsplit("-", 1)[1])
            assert pod_name == f"{w['metadata']['name']}-{index}" and index < w["spec"]["replicas"], (
                f"{host}: no such pod (replicas {w['spec']['replicas']})")
        for c in tmpl["spec"]["containers"]:
            for p in c.get("ports", []):
                if target in (p.get("name"), p["containerPort"]):
                    return c["name"], p["containerPort"]
    raise AssertionError(f"{host}:{port} reaches no container")


def split_addr(addr: str) -> tuple[str, int]:
    host, _, port = addr.rpartition(":")
    return host, int(port)


def url_addr(url: str) -> tuple[str, int]:
    from urllib.parse import urlsplit

    u = urlsplit(url)
    return u.hostname or "", u.port or (443 if u.scheme == "https" else 80)


def wiring(docs: list[dict], truth: dict) -> list[tuple[str, str, str, int, str]]:
    """(where, setting, host, port, expected container + port meaning) for every address a container dials."""
    out = []
    for _w, pod, c, svc in service_containers(docs):
        env = plain_env(c)
        if svc == "cerebellum":
            out.append((c, pod, *split_addr(effective(truth, svc, env, "sim_addr")), "sim", "grpc_port"))
            out.append((c, pod, *url_addr(effective(truth, svc, env, "brain_url")), "brain", "port"))
        if svc == "gateway":
            robots = effective(truth, svc, env, "robots")
            assert robots, "the gateway must name its robots (GATEWAY_ROBOTS) in k8s"
            for entry in robots.split(","):
                _rid, _, addrs = entry.partition("=")
                cereb, _, sim = addrs.partition("|")
                out.append((c, pod, *split_addr(cereb), "cerebellum", "grpc_port"))
                if sim:
                    out.append((c, pod, *split_addr(sim), "sim", "grpc_port"))
    return out


def test_k8s_addresses_reach_the_right_service_ports(overlay, truth):
    name, docs = overlay
    containers = {c["name"]: c for _w, _p, c, _s in service_containers(docs)}
    for c, pod, host, port, want, field in wiring(docs, truth):
        got, cport = resolve(docs, host, port, same_pod=pod)
        assert got == want, f"{name}: {c['name']} dials {host}:{port}, which reaches {got}, not {want}"
        bound = int(effective(truth, want, plain_env(containers[want]), field))
        assert cport == bound, f"{name}: {c['name']} dials {host}:{port} -> {want}:{cport}, but {want} binds {bound}"


def test_k8s_gateway_knows_every_robot_pod_by_id(overlay, truth):
    name, docs = overlay
    sts = next(d for d in docs if d["kind"] == "StatefulSet" and d["metadata"]["name"] == "robot")
    gw = next(c for _w, _p, c, s in service_containers(docs) if s == "gateway")
    robots = effective(truth, "gateway", plain_env(gw), "robots")
    ids = [e.partition("=")[0] for e in robots.split(",")]
    assert ids == [f"robot-{i}" for i in range(sts["spec"]["replicas"])], (
        f"{name}: GATEWAY_ROBOTS ids {ids} do not match the {sts['spec']['replicas']} robot pods")
    for entry in robots.split(","):
        rid, _, addrs = entry.partition("=")
        assert all(a.startswith(f"{rid}.") for a in addrs.split("|")), f"{name}: robot {rid} points at another pod"


# --- probes against real processes -------------------------------------------------------

def _free_port() -> int:
    from cerebra.cli.procs import free_port

    return free_port()


def _http_status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=2) as resp:
            return resp.status
    except urllib.error.HTTPError as err:
        return err.code
    except (urllib.error.URLError, OSError):
        return 0


# Runs each service the way a container with `readOnlyRootFilesystem: true` and an emptyDir on
# /tmp does: a private mount namespace (an unprivileged user namespace) where every mount is
# remounted read-only and /tmp is a fresh tmpfs. Exit 97/98: the sandbox could not be made.
_READ_ONLY_ROOT = r"""
for m in $(awk '{print $2}' /proc/self/mounts | sort -u); do
  case "$m" in /proc*|/sys*|/dev*) continue;; esac
  mount -o remount,ro,bind "$m" 2>/dev/null || true
done
mount -t tmpfs -o size=256m tmpfs /tmp || exit 97
probe="$K8S_RO_PROBE/.k8s-ro-probe"
if touch "$probe" 2>/dev/null; then rm -f "$probe"; exit 98; fi
exec "$@"
"""


def read_only_root_prefix() -> list[str]:
    """argv prefix that runs a command with a read-only root and a private /tmp, or [] if this
    machine cannot (no unshare / user namespaces): then the test still checks the probes."""
    import shutil
    import warnings

    argv = ["unshare", "--user", "--map-root-user", "--mount", "--propagation", "private",
            "sh", "-c", _READ_ONLY_ROOT, "k8s-read-only-root"]
    if Path(sys.prefix).resolve().is_relative_to("/tmp") or ROOT.resolve().is_relative_to("/tmp"):
        warnings.warn("the checkout or its venv lives under /tmp, which the sandbox replaces by a fresh tmpfs; "
                      "probes run on a writable root", stacklevel=2)
        return []
    if shutil.which("unshare"):
        r = subprocess.run([*argv, "true"], env={**os.environ, "K8S_RO_PROBE": str(ROOT)}, capture_output=True,
                           timeout=30)
        if r.returncode == 0:
            return argv
    warnings.warn("cannot make a read-only root here (unshare/user namespaces); probes run on a writable root",
                  stacklevel=2)
    return []


def test_k8s_probes_answer_on_the_real_services_with_a_read_only_root(rendered, truth):
    """Start the dev overlay's four containers as local processes, with the manifest's env (ports
    remapped to free ones, hosts to loopback, the token from the dev Secret), on a read-only root
    with only /tmp writable like the pods; hit every probe on the port it names; then send an
    instruction through the gateway to robot-0 and see the robot driven by the brain."""
    from cerebra.cli.procs import ProcessGroup, ServiceProcess, console_script

    docs = rendered["dev"]
    conts = {c["name"]: (c, pod) for _w, pod, c, _s in service_containers(docs)}
    ports = {(n, p["containerPort"]): _free_port() for n, (c, _pod) in conts.items() for p in c.get("ports", [])}
    secret = next(d for d in docs if d["kind"] == "Secret" and d["metadata"]["name"].startswith("cerebra-secrets"))
    import base64

    secrets = {k: base64.b64decode(v).decode() for k, v in secret["data"].items()}
    sandbox = read_only_root_prefix()

    def local_env(svc: str) -> dict[str, str]:
        c, pod = conts[svc]
        env = plain_env(c, secrets=secrets)
        for f in port_fields(truth, svc):
            for e in truth[svc]["fields"][f]["env"]:
                if e in env:
                    env[e] = str(ports[(svc, int(env[e]))])
        for cc, _pod, host, port, _want, _field in wiring(docs, truth):
            if cc is not c:
                continue
            target = resolve(docs, host, port, same_pod=pod)
            for k, v in env.items():
                if f"{host}:{port}" in v:
                    env[k] = v.replace(f"{host}:{port}", f"127.0.0.1:{ports[target]}")
        # the pod's emptyDir paths (/tmp, /cache) become private dirs under this process's /tmp
        base = f"/tmp/k8s-{svc}" if sandbox else tempfile.mkdtemp(prefix=f"k8s-{svc}-")
        for k in ("HOME", "MPLCONFIGDIR", "XDG_CACHE_HOME", "HF_HOME"):
            if k in env:
                env[k] = f"{base}/{k.lower()}"
        return {**env, "K8S_RO_PROBE": str(ROOT)}

    order = ["sim", "brain", "cerebellum", "gateway"]
    log = tempfile.NamedTemporaryFile("w+", prefix="k8s-probes-", suffix=".log")
    with log, ProcessGroup(log=log) as group:
        for svc in order:
            group.add(ServiceProcess(svc, [*sandbox, console_script(f"cerebra-{svc}")], env=local_env(svc)), wait_s=10)
        failures = []
        for svc in order:
            deadline = time.monotonic() + 120  # readiness may wait for the sim; shared CI machines are slow
            c, _pod = conts[svc]
            named = {p.get("name"): p["containerPort"] for p in c.get("ports", [])}
            for probe in ("startupProbe", "livenessProbe", "readinessProbe"):
                spec = c.get(probe, {}).get("httpGet")
                if not spec:
                    continue
                cport = named.get(spec["port"], spec["port"])
                url = f"http://127.0.0.1:{ports[(svc, cport)]}{spec['path']}"
                status = 0
                while time.monotonic() < deadline:
                    status = _http_status(url)
                    if status in (200, 404, 405) or not group[svc].alive():  # 404: no such path, final
                        break
                    time.sleep(0.25)
                if status != 200:
                    failures.append(f"{svc} {probe} {spec['path']} on {spec['port']}: HTTP {status}"
                                    f"{'' if group[svc].alive() else ' (process exited)'}")
        if not failures:
            failures += _drive_robot_0(f"http://127.0.0.1:{ports[('gateway', 8080)]}", secrets["gateway-token"])
        if failures:
            log.seek(0)
            pytest.fail("; ".join(failures) + "\n--- service output (tail) ---\n" + log.read()[-4000:])


def _drive_robot_0(gateway: str, token: str) -> list[str]:
    """POST an instruction for robot-0 with the Secret's token; robot-0 must be moving on brain answers."""
    body = json.dumps({"text": "go to the white cylinder"}).encode()
    req = urllib.request.Request(f"{gateway}/robots/robot-0/instruction", data=body, method="POST",
                                 headers={"Content-Type": "application/json", "Authorization": f"Bearer {token}"})
    try:
        urllib.request.urlopen(req, timeout=5).close()
    except urllib.error.HTTPError as err:
        return [f"gateway refused the instruction with the dev Secret's token: HTTP {err.code}"]
    status: dict = {}
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        with urllib.request.urlopen(f"{gateway}/robots/robot-0/status", timeout=5) as resp:
            status = json.load(resp)
        if status.get("brain_model") and status.get("source") not in (None, "stop"):  # the brain answered
            return []
        time.sleep(0.5)
    return [f"robot-0 got no brain answer through the manifests' wiring: {status}"]
