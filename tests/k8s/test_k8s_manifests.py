"""The kustomize overlays render, validate against the Kubernetes schemas offline, and hold
the properties an operator relies on: sized and probed containers, non-root, secrets out of
the manifests, and network policies that let exactly the stack's own paths through."""

from __future__ import annotations

import filecmp
import json
import os
import re
import subprocess
from pathlib import Path

import kubernetes_validate
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
K8S = ROOT / "deploy" / "k8s"
WORKLOADS = {"Deployment", "StatefulSet", "DaemonSet", "Job"}
# Containers whose root filesystem must stay writable (images we do not build), and why.
WRITABLE_ROOT_OK = {"vllm"}  # vLLM/torch/triton write caches inside the image
SECRETISH = re.compile(r"(TOKEN|API_KEY|PASSWORD|SECRET)", re.I)
# Oldest Kubernetes we claim and the newest schema kubernetes-validate ships.
K8S_VERSIONS = ["1.29.0", kubernetes_validate.latest_version()]


def workloads(docs: list[dict]) -> list[dict]:
    return [d for d in docs if d["kind"] in WORKLOADS]


def containers(docs: list[dict]):
    for w in workloads(docs):
        spec = w["spec"]["template"]["spec"]
        for c in spec.get("containers", []):
            yield w, spec, c


def find(docs: list[dict], kind: str, name: str) -> dict:
    hits = [d for d in docs if d["kind"] == kind and d["metadata"]["name"] == name]
    assert hits, f"no {kind}/{name} in the rendered overlay"
    return hits[0]


def test_k8s_overlays_validate_against_schemas(overlay):
    name, docs = overlay
    assert docs, f"{name} rendered nothing"
    for version in K8S_VERSIONS:
        for doc in docs:
            try:
                kubernetes_validate.validate(doc, version, strict=True)
            except kubernetes_validate.ValidationError as err:
                pytest.fail(f"{name}: {doc['kind']}/{doc['metadata']['name']} invalid for k8s {version}: {err.message}")


def test_k8s_every_container_is_sized_probed_and_unprivileged(overlay):
    name, docs = overlay
    seen = 0
    for w, pod, c in containers(docs):
        where = f"{name}: {w['kind']}/{w['metadata']['name']} container {c['name']}"
        seen += 1
        res = c.get("resources", {})
        for part in ("requests", "limits"):
            for r in ("cpu", "memory"):
                assert r in res.get(part, {}), f"{where}: no {part}.{r}"
        assert "livenessProbe" in c and "readinessProbe" in c, f"{where}: needs liveness and readiness probes"
        port_names = {p.get("name") for p in c.get("ports", [])} | {p["containerPort"] for p in c.get("ports", [])}
        for probe_name in ("startupProbe", "livenessProbe", "readinessProbe"):
            probe = c.get(probe_name)
            if probe and "httpGet" in probe:
                assert probe["httpGet"]["port"] in port_names, f"{where}: {probe_name} port is not a declared port"
        psc, csc = pod.get("securityContext", {}), c.get("securityContext", {})
        assert csc.get("runAsNonRoot", psc.get("runAsNonRoot")) is True, f"{where}: must run as non-root"
        assert csc.get("runAsUser", psc.get("runAsUser", 1)) != 0, f"{where}: runAsUser 0"
        assert csc.get("allowPrivilegeEscalation") is False, f"{where}: allowPrivilegeEscalation must be false"
        assert csc.get("capabilities", {}).get("drop") == ["ALL"], f"{where}: must drop ALL capabilities"
        assert pod.get("automountServiceAccountToken") is False, f"{where}: no API token needed"
        if c["name"] not in WRITABLE_ROOT_OK:
            assert csc.get("readOnlyRootFilesystem") is True, f"{where}: root filesystem must be read-only"
            mounts = [m["mountPath"] for m in c.get("volumeMounts", [])]
            for env in c.get("env", []):
                if env["name"] in {"HOME", "MPLCONFIGDIR", "XDG_CACHE_HOME", "HF_HOME", "TMPDIR"}:
                    path = env["value"]
                    assert any(path == m or path.startswith(m.rstrip("/") + "/") for m in mounts), (
                        f"{where}: {env['name']}={path} is not on a writable volume (root is read-only)")
            assert any(m == "/tmp" for m in mounts), f"{where}: read-only root needs a /tmp volume"
    assert seen >= 4, f"{name}: expected at least sim, cerebellum, brain and gateway containers"


def test_k8s_secrets_come_from_secret_objects(overlay):
    name, docs = overlay
    for _w, _pod, c in containers(docs):
        for env in c.get("env", []):
            if SECRETISH.search(env["name"]):
                assert "value" not in env, f"{name}: {c['name']} sets {env['name']} inline; use a Secret"
                assert "secretKeyRef" in env.get("valueFrom", {}), f"{name}: {c['name']} {env['name']} not from a Secret"
        for arg in c.get("args", []) + c.get("command", []):
            assert not re.search(r"--(api-key|token)=", arg), f"{name}: {c['name']} passes a secret on the command line"
    gw = find(docs, "Deployment", "gateway")["spec"]["template"]["spec"]["containers"][0]
    token = next(e for e in gw["env"] if e["name"] == "GATEWAY_TOKEN")
    assert token["valueFrom"]["secretKeyRef"].get("optional", False) is False, "the gateway must not start without a token"


def test_k8s_dev_is_one_robot_with_the_rule_brain(rendered):
    docs = rendered["dev"]
    assert find(docs, "StatefulSet", "robot")["spec"]["replicas"] == 1
    brain = find(docs, "Deployment", "brain")["spec"]["template"]["spec"]["containers"][0]
    assert {e["name"]: e.get("value") for e in brain["env"]}["VLA_BACKEND"] == "rule"
    assert not [d for d in docs if d["kind"] == "HorizontalPodAutoscaler"]


def test_k8s_fleet_scales_robots_and_puts_the_model_brain_on_gpus(rendered):
    docs = rendered["fleet"]
    assert find(docs, "StatefulSet", "robot")["spec"]["replicas"] > 1
    pod = find(docs, "Deployment", "brain")["spec"]["template"]["spec"]
    brain = pod["containers"][0]
    env = {e["name"]: e.get("value") for e in brain["env"]}
    assert env["VLA_BACKEND"] == "local-model" and env["LOCAL_DEVICE"] == "cuda"
    assert brain["resources"]["limits"]["nvidia.com/gpu"] == "1"
    assert pod["nodeSelector"], "the model brain must be pinned to GPU nodes"
    mounts = {m["mountPath"] for m in brain["volumeMounts"]}
    assert any(env["LOCAL_MODEL_DIR"].startswith(m + "/") for m in mounts), "LOCAL_MODEL_DIR is not on a volume"
    hpa = find(docs, "HorizontalPodAutoscaler", "brain")["spec"]
    assert hpa["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment", "name": "brain"}
    assert hpa["maxReplicas"] > hpa["minReplicas"] >= 1


def test_k8s_vllm_overlay_points_the_cloud_backend_at_vllm(rendered):
    docs = rendered["vllm"]
    brain = find(docs, "Deployment", "brain")["spec"]["template"]["spec"]["containers"][0]
    env = {e["name"]: e.get("value") for e in brain["env"]}
    assert env["VLA_BACKEND"] == "cloud"
    svc = find(docs, "Service", "vllm")
    port = svc["spec"]["ports"][0]["port"]
    assert env["CLOUD_BASE_URL"] == f"http://vllm:{port}/v1"
    vllm = find(docs, "Deployment", "vllm")["spec"]["template"]["spec"]
    args = vllm["containers"][0]["args"]
    served = next(a.split("=", 1)[1] for a in args if a.startswith("--served-model-name="))
    assert env["CLOUD_MODEL"] == served, "the brain must ask for the model name vLLM serves"
    assert f"--port={port}" in args
    # the brain sends the camera frame and, with VLM_MAP_IMAGE=true, the map: vLLM must accept both
    limit = json.loads(next(a.split("=", 1)[1] for a in args if a.startswith("--limit-mm-per-prompt=")))
    assert limit["image"] >= 2
    assert vllm["containers"][0]["resources"]["limits"]["nvidia.com/gpu"] == "1" and vllm["nodeSelector"]
    # a brain that waits on vLLM has an idle CPU: it is sized by replicas, not by a CPU HPA
    assert find(docs, "Deployment", "brain")["spec"]["replicas"] >= 2
    assert not [h for h in docs if h["kind"] == "HorizontalPodAutoscaler" and h["spec"]["scaleTargetRef"]["name"] == "brain"
                and any(m["type"] == "Resource" for m in h["spec"]["metrics"])]
    # the brain's API key and vLLM's --api-key come from the same Secret key
    key = next(e for e in brain["env"] if e["name"] == "CLOUD_API_KEY")["valueFrom"]["secretKeyRef"]
    vkey = next(e for e in vllm["containers"][0]["env"] if e["name"] == "VLLM_API_KEY")["valueFrom"]["secretKeyRef"]
    assert (key["name"], key["key"]) == (vkey["name"], vkey["key"])


def test_k8s_services_select_pods_and_ports_that_exist(overlay):
    name, docs = overlay
    pods = [(w["spec"]["template"]["metadata"]["labels"], w["spec"]["template"]["spec"]) for w in workloads(docs)]
    for svc in [d for d in docs if d["kind"] == "Service"]:
        sel = svc["spec"]["selector"]
        matched = [spec for labels, spec in pods if all(labels.get(k) == v for k, v in sel.items())]
        assert matched, f"{name}: Service {svc['metadata']['name']} selects no pod"
        declared = {p.get("name") for spec in matched for c in spec["containers"] for p in c.get("ports", [])}
        declared |= {p["containerPort"] for spec in matched for c in spec["containers"] for p in c.get("ports", [])}
        for port in svc["spec"]["ports"]:
            assert port.get("targetPort", port["port"]) in declared, (
                f"{name}: Service {svc['metadata']['name']} targets port {port.get('targetPort')} no container declares")
        ann = svc["metadata"].get("annotations", {})
        if ann.get("prometheus.io/scrape") == "true":
            assert int(ann["prometheus.io/port"]) in declared


def test_k8s_grafana_dashboard_configmap_matches_deploy_grafana(rendered):
    src_dir = ROOT / "deploy" / "grafana" / "dashboards"
    copies = sorted((K8S / "base" / "grafana").glob("*.json"))
    if src_dir.is_dir():
        sources = sorted(src_dir.glob("*.json"))
        assert [p.name for p in copies] == [p.name for p in sources], "run deploy/k8s/sync-grafana.sh"
        for a, b in zip(copies, sources, strict=True):
            assert filecmp.cmp(a, b, shallow=False), f"{a.name} differs from deploy/grafana; run deploy/k8s/sync-grafana.sh"
    for name, docs in rendered.items():
        cm = find(docs, "ConfigMap", "cerebra-grafana-dashboards")
        assert cm["metadata"]["labels"].get("grafana_dashboard") == "1", f"{name}: Grafana's sidecar needs the label"
        assert sorted(cm["data"]) == [p.name for p in copies]


# --- NetworkPolicy semantics -------------------------------------------------------------

def _match(selector: dict | None, labels: dict) -> bool:
    """A label selector (matchLabels + matchExpressions In/NotIn/Exists/DoesNotExist); {} matches all."""
    if selector is None:
        return True
    for k, v in selector.get("matchLabels", {}).items():
        if labels.get(k) != v:
            return False
    for e in selector.get("matchExpressions", []):
        op, key, values = e["operator"], e["key"], e.get("values", [])
        if op == "In" and labels.get(key) not in values:
            return False
        if op == "NotIn" and labels.get(key) in values:
            return False
        if op == "Exists" and key not in labels:
            return False
        if op == "DoesNotExist" and key in labels:
            return False
    return True


Peer = tuple[dict | None, str | None]  # (pod labels, namespace); (None, None) = outside the cluster


def _peer_ok(rule_peers: list[dict] | None, peer: Peer, policy_ns: str) -> bool:
    if rule_peers is None:  # no from/to: every peer
        return True
    labels, ns = peer
    for p in rule_peers:
        if "ipBlock" in p:
            if labels is None:  # an outside address (we treat ipBlock as "outside")
                return True
            continue
        if labels is None:
            continue
        if "namespaceSelector" in p:
            if not _match(p["namespaceSelector"], {"kubernetes.io/metadata.name": ns}):
                continue
        elif ns != policy_ns:
            continue
        if _match(p.get("podSelector"), labels):
            return True
    return False


def _port_ok(ports: list[dict] | None, port: int) -> bool:
    return ports is None or any(p.get("port") == port for p in ports)


def _direction_allows(policies: list[dict], pod: Peer, other: Peer, port: int, direction: str) -> bool:
    labels, ns = pod
    key, peers_key = ("ingress", "from") if direction == "Ingress" else ("egress", "to")
    selecting = [p for p in policies if p["metadata"].get("namespace") == ns
                 and _match(p["spec"]["podSelector"], labels) and direction in p["spec"].get("policyTypes", [])]
    if not selecting:
        return True
    return any(_peer_ok(rule.get(peers_key), other, ns) and _port_ok(rule.get("ports"), port)
               for p in selecting for rule in p["spec"].get(key, []))


def allowed(docs: list[dict], src: Peer, dst: Peer, port: int) -> bool:
    policies = [d for d in docs if d["kind"] == "NetworkPolicy"]
    egress = src[0] is None or _direction_allows(policies, src, dst, port, "Egress")
    return egress and _direction_allows(policies, dst, src, port, "Ingress")


def test_k8s_network_policies_allow_only_the_stacks_paths(overlay):
    name, docs = overlay
    ns = find(docs, "Deployment", "gateway")["metadata"]["namespace"]

    def pod(app: str) -> Peer:
        return {"app.kubernetes.io/name": app, "app.kubernetes.io/part-of": "cerebra"}, ns

    outside: Peer = (None, None)
    prometheus: Peer = ({"app.kubernetes.io/name": "prometheus"}, "monitoring")
    stranger: Peer = ({"app": "something-else"}, ns)
    other_ns: Peer = ({"app.kubernetes.io/name": "gateway"}, "other")
    gateway, robot, brain = pod("gateway"), pod("robot"), pod("brain")
    expect = [
        (outside, gateway, 8080, True), (other_ns, gateway, 8080, True),
        (outside, brain, 8000, False), (outside, robot, 50052, False), (outside, robot, 50051, False),
        (gateway, robot, 50052, True), (gateway, robot, 50051, True),  # instructions; live view
        (robot, brain, 8000, True),
        (gateway, brain, 8000, False), (stranger, brain, 8000, False), (stranger, robot, 50051, False),
        (other_ns, robot, 50052, False), (brain, robot, 50051, False), (robot, gateway, 8080, False),
        (prometheus, robot, 9101, True), (prometheus, robot, 9102, True), (prometheus, brain, 8000, True),
        (prometheus, robot, 50051, False), (stranger, robot, 9102, False),
        (robot, outside, 443, False), (gateway, outside, 443, False),
    ]
    if name == "vllm":
        vllm = pod("vllm")
        expect += [(brain, vllm, 8000, True), (robot, vllm, 8000, False), (outside, vllm, 8000, False),
                   (gateway, vllm, 8000, False), (prometheus, vllm, 8000, True)]
    else:
        expect += [(brain, outside, 443, False)]
    wrong = [f"{s[0] and s[0].get('app.kubernetes.io/name', s[0])} -> "
             f"{d[0] and d[0].get('app.kubernetes.io/name')}:{p} expected {'allowed' if ok else 'denied'}"
             for s, d, p, ok in expect if allowed(docs, s, d, p) != ok]
    assert not wrong, f"{name}: " + "; ".join(wrong)


def test_k8s_manifest_files_are_tidy():
    """Every YAML under deploy/k8s is referenced by some kustomization (no dead files)."""
    referenced: set[Path] = set()

    for kfile in K8S.rglob("kustomization.yaml"):
        k = yaml.safe_load(kfile.read_text())
        for key in ("resources", "components"):
            for r in k.get(key, []):
                referenced.add((kfile.parent / r).resolve())
        for p in k.get("patches", []):
            if "path" in p:
                referenced.add((kfile.parent / p["path"]).resolve())
    for f in K8S.rglob("*.yaml"):
        if f.name == "kustomization.yaml":
            continue
        assert f.resolve() in referenced, f"{f.relative_to(ROOT)} is not used by any kustomization"


def test_k8s_images_are_the_ones_compose_builds(rendered):
    """Our cerebra/* images carry the names docker compose gives them, so `docker compose build`
    (then `kind load docker-image ...` or a push) feeds the cluster."""
    files = sorted(ROOT.glob("docker-compose*.yml"))
    if not files:
        pytest.skip("no docker-compose*.yml in this checkout to compare with")
    compose_images = set()
    for f in files:
        for svc in (yaml.safe_load(f.read_text()) or {}).get("services", {}).values():
            if "image" in svc:
                compose_images.add(re.sub(r":\$\{[^}]*\}$|:[^/:]+$", "", svc["image"]))
    for name, docs in rendered.items():
        for _w, _pod, c in containers(docs):
            repo = c["image"].rsplit(":", 1)[0]
            if repo.startswith("cerebra/"):
                assert repo in compose_images, f"{name}: {c['name']} image {repo} is not built by compose ({compose_images})"


def test_k8s_servicemonitor_component_scrapes_every_service_under_its_compose_job_name(tmp_path, kubectl_bin):
    """With the Prometheus Operator component, Prometheus gets the same `job` names as the compose
    scrape config, so deploy/prometheus rules and the Grafana dashboard work unchanged."""
    rel = lambda p: os.path.relpath(p, tmp_path)  # noqa: E731
    (tmp_path / "kustomization.yaml").write_text(yaml.safe_dump({
        "namespace": "cerebra-test", "resources": [rel(K8S / "overlays" / "fleet")],
        "components": [rel(K8S / "components" / "servicemonitor")]}))
    proc = subprocess.run([kubectl_bin, "kustomize", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    docs = [d for d in yaml.safe_load_all(proc.stdout) if d]
    (sm,) = [d for d in docs if d["kind"] == "ServiceMonitor"]
    jobs_label = sm["spec"]["jobLabel"]
    ports = {e["port"] for e in sm["spec"]["endpoints"]}
    selected = [d for d in docs if d["kind"] == "Service" and _match(sm["spec"]["selector"], d["metadata"]["labels"])]
    by_job = {s["metadata"]["labels"][jobs_label]: s for s in selected}
    compose_jobs = {j["job_name"] for j in yaml.safe_load((ROOT / "deploy/prometheus/prometheus.yml").read_text())
                    ["scrape_configs"]} - {"prometheus"}
    assert set(by_job) == compose_jobs, f"ServiceMonitor jobs {sorted(by_job)} != compose jobs {sorted(compose_jobs)}"
    for job, svc in by_job.items():
        names = [p["name"] for p in svc["spec"]["ports"] if p["name"] in ports]
        assert len(names) == 1, f"{job}: Service {svc['metadata']['name']} must expose exactly one scraped port, has {names}"
        assert svc["metadata"]["namespace"] == sm["metadata"]["namespace"]
