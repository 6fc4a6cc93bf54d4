#!/usr/bin/env python3
"""Run the dev overlay's pods in Docker the way Kubernetes would, to catch what a render cannot.

Each container gets exactly the env of the rendered manifest (Secret refs resolved from the
overlay's generated Secret), its securityContext (uid, read-only root, no capabilities, no
privilege escalation) and its emptyDir volumes as tmpfs; the containers of one pod share a
network namespace, and the Service / pod DNS names (`brain`, `robot-0.robot`) are network
aliases. Then every probe is run inside its container, an instruction goes in through the
gateway, and the robot must move. Needs a Docker engine (DOCKER_HOST) and the images from
`docker compose build`; removes everything it started.

    DOCKER_HOST=unix:///path/docker.sock deploy/k8s/smoke-docker.py
"""

from __future__ import annotations

import base64
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

K8S = Path(__file__).resolve().parent
PREFIX = "cerebra-k8s-smoke"


def sh(*argv: str, check: bool = True, timeout: float = 180) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(list(argv), capture_output=True, text=True, check=check, timeout=timeout)
    except subprocess.TimeoutExpired:  # a loaded machine: report, let the caller retry
        return subprocess.CompletedProcess(list(argv), 124, "", f"timed out after {timeout:.0f}s")


def render() -> list[dict]:
    out = sh("kubectl", "kustomize", str(K8S / "overlays" / "dev")).stdout
    return [d for d in yaml.safe_load_all(out) if d]


def docker_args(pod: dict, c: dict, secrets: dict[str, dict[str, str]]) -> list[str]:
    psc, csc = pod.get("securityContext", {}), c.get("securityContext", {})
    args = ["--user", f"{csc.get('runAsUser', psc.get('runAsUser'))}:{csc.get('runAsGroup', psc.get('runAsGroup'))}"]
    if csc.get("readOnlyRootFilesystem"):
        args.append("--read-only")
    if csc.get("allowPrivilegeEscalation") is False:
        args += ["--security-opt", "no-new-privileges"]
    for cap in csc.get("capabilities", {}).get("drop", []):
        args += ["--cap-drop", cap]
    vols = {v["name"]: v for v in pod.get("volumes", [])}
    for m in c.get("volumeMounts", []):
        v = vols[m["name"]]
        assert "emptyDir" in v, f"{c['name']}: only emptyDir volumes are smoke-tested, not {v}"
        size = v["emptyDir"].get("sizeLimit", "64Mi").replace("Mi", "m").replace("Gi", "g")
        args += ["--tmpfs", f"{m['mountPath']}:size={size},uid={psc.get('runAsUser')},gid={psc.get('fsGroup')}"]
    for e in c.get("env", []):
        if "value" in e:
            val = e["value"]
        else:
            ref = e["valueFrom"]["secretKeyRef"]
            val = secrets.get(ref["name"], {}).get(ref["key"])
            if val is None:
                assert ref.get("optional"), f"{c['name']}: Secret {ref['name']}/{ref['key']} missing"
                continue
        args += ["-e", f"{e['name']}={val}"]
    lim = c["resources"]["limits"]
    args += ["--cpus", str(float(lim["cpu"][:-1]) / 1000 if lim["cpu"].endswith("m") else float(lim["cpu"])),
             "--memory", lim["memory"].replace("Mi", "m").replace("Gi", "g")]
    return args


def probe(container: str, c: dict, which: str) -> tuple[bool, str]:
    spec = c.get(which, {}).get("httpGet")
    if not spec:
        return True, "none"
    ports = {p.get("name"): p["containerPort"] for p in c.get("ports", [])}
    port = ports.get(spec["port"], spec["port"])
    code = ("import urllib.request as u, urllib.error as e\n"
            f"try: print(u.urlopen('http://127.0.0.1:{port}{spec['path']}', timeout=3).status)\n"
            "except e.HTTPError as x: print(x.code)\n")
    r = sh("docker", "exec", container, "python", "-c", code, check=False, timeout=60)
    return r.stdout.strip() == "200", f"{spec['path']} -> {r.stdout.strip() or r.stderr.strip()[-200:]}"


def main() -> int:
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # `timeout` / Ctrl-C: still remove what we started
    docs = render()
    secrets = {d["metadata"]["name"]: {k: base64.b64decode(v).decode() for k, v in d.get("data", {}).items()}
               for d in docs if d["kind"] == "Secret"}
    names: list[str] = []
    net = f"{PREFIX}-net"
    sh("docker", "network", "rm", net, check=False)
    sh("docker", "network", "create", net)
    ok = True
    try:
        started: list[tuple[str, dict]] = []
        # brain first, then robot-0 (sim owns the pod's network namespace), then the gateway
        order = {"brain": 0, "robot": 1, "gateway": 2}
        workloads = sorted((d for d in docs if d["kind"] in {"Deployment", "StatefulSet"}),
                           key=lambda d: order[d["metadata"]["name"]])
        for w in workloads:
            pod = w["spec"]["template"]["spec"]
            pod_name = f"{w['metadata']['name']}-0" if w["kind"] == "StatefulSet" else w["metadata"]["name"]
            aliases = [w["metadata"]["name"]] if w["kind"] == "Deployment" else [f"{pod_name}.{w['spec']['serviceName']}"]
            first = None
            for c in pod["containers"]:
                name = f"{PREFIX}-{pod_name}-{c['name']}"
                net_args = (["--network", net, "--hostname", pod_name] + [a for al in aliases for a in ("--network-alias", al)]
                            if first is None else ["--network", f"container:{first}"])
                sh("docker", "rm", "-f", name, check=False)
                r = sh("docker", "run", "-d", "--name", name, "--init", *net_args, *docker_args(pod, c, secrets),
                       c["image"], check=False)
                if r.returncode != 0:
                    print(f"FAIL start {name}: {r.stderr.strip()}")
                    return 1
                names.append(name)
                started.append((name, c))
                first = first or name
        deadline = time.monotonic() + 300
        for name, c in started:
            for which in ("startupProbe", "livenessProbe", "readinessProbe"):
                good, what = probe(name, c, which)
                while not good and time.monotonic() < deadline:
                    time.sleep(2)
                    good, what = probe(name, c, which)
                print(f"{'ok  ' if good else 'FAIL'} {name} {which} {what}")
                ok &= good
        gw = f"{PREFIX}-gateway-gateway"
        token = secrets[next(n for n in secrets if n.startswith("cerebra-secrets"))]["gateway-token"]
        code = ("import json, time, urllib.request as u\n"
                f"h = {{'Authorization': 'Bearer {token}', 'Content-Type': 'application/json'}}\n"
                "r = u.urlopen(u.Request('http://127.0.0.1:8080/instruction', data=json.dumps({'text': 'go to the white cylinder'}).encode(), headers=h), timeout=5)\n"
                "time.sleep(6)\n"
                "print(u.urlopen('http://127.0.0.1:8080/robots/robot-0/status', timeout=5).read().decode())\n")
        r = sh("docker", "exec", gw, "python", "-c", code, check=False, timeout=120)
        try:
            status = json.loads(r.stdout)
        except json.JSONDecodeError:
            print(f"FAIL instruction via gateway: {r.stdout[-300:]} {r.stderr[-500:]}")
            return 1
        twist = status.get("last_twist") or {}
        moving = abs(twist.get("linear_x", 0)) + abs(twist.get("angular_z", 0)) > 0
        print(f"{'ok  ' if moving else 'FAIL'} robot-0 moves after an instruction via the gateway: "
              f"source={status.get('source')} twist={twist}")
        ok &= moving
        if not ok:
            for n in names:
                print(f"--- {n} logs ---\n" + sh("docker", "logs", "--tail", "15", n, check=False).stderr[-1500:])
        return 0 if ok else 1
    finally:
        for n in reversed(names):
            sh("docker", "rm", "-f", n, check=False)
        sh("docker", "network", "rm", net, check=False)


if __name__ == "__main__":
    sys.exit(main())
