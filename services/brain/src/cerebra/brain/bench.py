"""`cerebra bench brain`: rule /act latency (sequential keep-alive), throughput (wrk, 8 connections),
goodput (successful /act answers per second) at 8 and 32 connections (at 32 each worker admits
its capacity and refuses the rest with 503) and /health latency while /act is saturated.
Last stdout line: one JSON object of figures."""

from __future__ import annotations

import argparse
import base64
import http.client
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import cv2
import numpy as np

from cerebra.common.polling import wait_until
from cerebra.common.procs import console_script, http_ok
from cerebra.common.robot import MOBILE_BASE


def request_body() -> bytes:
    """~3.6 kB: a 320x240 q80 JPEG of a cylinder scene, an instruction and a scan summary."""
    img = np.zeros((240, 320, 3), np.uint8)
    img[:110] = (200, 175, 150)
    img[110:132] = (110, 120, 130)
    img[132:] = (95, 100, 105)
    img[80:170, 140:180] = 250  # the target is emissive white in the sim
    ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    scan = {"ok": True, "angle_min": 0.0, "angle_max": 6.2657, "angle_increment": 0.01745,
            "range_min": MOBILE_BASE.range_min, "range_max": MOBILE_BASE.range_max, "ranges_valid_ratio": 0.98,
            "global_min_m": 0.71, "global_med_m": 1.84,
            "front_min_m": 1.52, "left_min_m": 0.93, "right_min_m": 1.21, "obstacle_front": False,
            "scan_age_s": 0.05}
    body = {"instruction": "go to the white cylinder", "image_b64": base64.b64encode(jpg.tobytes()).decode(),
            "timestamp": time.time(), "sensor_context": {"source": "laser_scan", "scan": scan}}
    return json.dumps(body).encode()


def start_brain(extra: list[str]) -> tuple[subprocess.Popen[str], str, int]:
    proc = subprocess.Popen([console_script("cerebra-brain"), "--host", "127.0.0.1", "--port", "0", "--backend",
                             "rule", *extra], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if "listening on" in line:
            port = int(line.strip().rsplit(":", 1)[1])
            break
    else:
        raise SystemExit("cerebra-brain did not start")
    try:
        wait_until(lambda: http_ok(f"http://127.0.0.1:{port}/health", timeout_s=2.0), 30, "cerebra-brain /health")
    except TimeoutError as err:
        proc.terminate()
        raise SystemExit(f"cerebra-brain not ready: {err}") from None
    return proc, "127.0.0.1", port


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q / 100 * len(s)))]


def sequential(host: str, port: int, body: bytes, n: int) -> list[float]:
    conn = http.client.HTTPConnection(host, port, timeout=10)
    headers = {"Content-Type": "application/json"}
    out = []
    for i in range(n + 50):
        t0 = time.perf_counter()
        conn.request("POST", "/act", body, headers)
        resp = conn.getresponse()
        resp.read()
        dt = time.perf_counter() - t0
        if resp.status != 200:
            raise SystemExit(f"/act answered {resp.status}")
        if i >= 50:
            out.append(dt * 1000)
    conn.close()
    return out


def wrk(host: str, port: int, body: bytes, seconds: float, conns: int,
        refusals_ok: bool = False) -> tuple[float, float, int]:
    """(answers per second, successful answers per second, successful answers); non-2xx answers
    fail the run unless `refusals_ok`."""
    exe = shutil.which("wrk")
    if not exe:
        raise SystemExit("wrk not found (apt-get install wrk)")
    with tempfile.TemporaryDirectory() as tmp:
        with open(os.path.join(tmp, "body.json"), "wb") as f:
            f.write(body)
        lua = os.path.join(tmp, "act.lua")
        with open(lua, "w") as f:
            f.write('wrk.method = "POST"\nwrk.headers["Content-Type"] = "application/json"\n'
                    f'local f = io.open("{tmp}/body.json", "rb")\nwrk.body = f:read("*a")\nf:close()\n'
                    'local bad = 0\nfunction response(status, headers, body)\n'
                    '  if status ~= 200 then bad = bad + 1 end\nend\n')
        out = subprocess.run([exe, "-t1", f"-c{conns}", f"-d{seconds:.0f}s", "-s", lua, f"http://{host}:{port}/act"],
                             capture_output=True, text=True, check=True).stdout
    print(out.strip(), file=sys.stderr)
    non_2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    if non_2xx and not refusals_ok:
        raise SystemExit("wrk saw non-2xx answers")
    rate, total = re.search(r"Requests/sec:\s+([\d.]+)", out), re.search(r"(\d+) requests in", out)
    if not rate or not total:
        raise SystemExit("could not parse wrk output")
    rps, n = float(rate.group(1)), int(total.group(1))
    bad = int(non_2xx.group(1)) if non_2xx else 0
    return rps, rps * (n - bad) / max(n, 1), n - bad


def tree_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) used so far by a process and its live children (the brain's
    worker processes), from /proc (Linux)."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            children = [int(c) for c in f.read().split()]
    except OSError:
        children = []
    total = 0.0
    for p in (pid, *children):
        try:
            with open(f"/proc/{p}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")   # utime, stime
    return total


def goodput(host: str, port: int, body: bytes, seconds: float, pid: int, rounds: int = 3) -> dict[int, tuple[float, float]]:
    """{connections: (successful /act answers per second, brain CPU microseconds per success)} at 8
    and 32 connections, the two alternated in `rounds` short runs each so a change in the machine's
    other load biases neither. CPU per success does not depend on that load at all: it shows what
    refusing the excess costs."""
    rates: dict[int, list[float]] = {8: [], 32: []}
    cpu: dict[int, float] = {8: 0.0, 32: 0.0}
    oks: dict[int, int] = {8: 0, 32: 0}
    for _ in range(rounds):
        for conns, out in rates.items():
            before = tree_cpu_s(pid)
            _, ok_rps, ok = wrk(host, port, body, max(seconds / rounds, 1.0), conns, refusals_ok=True)
            cpu[conns] += tree_cpu_s(pid) - before
            oks[conns] += ok
            out.append(ok_rps)
    return {c: (sum(rates[c]) / rounds, cpu[c] / max(oks[c], 1) * 1e6) for c in rates}


def health_under_load(host: str, port: int, body: bytes, seconds: float, conns: int) -> tuple[list[float], float]:
    result: dict[str, float] = {}
    t = threading.Thread(target=lambda: result.update(rps=wrk(host, port, body, seconds, conns)[0]))
    t.start()
    time.sleep(1.0)
    lat = []
    conn = http.client.HTTPConnection(host, port, timeout=10)
    end = time.monotonic() + seconds - 2.0
    while time.monotonic() < end:
        t0 = time.perf_counter()
        conn.request("GET", "/health")
        conn.getresponse().read()
        lat.append((time.perf_counter() - t0) * 1000)
        time.sleep(0.02)
    t.join()
    return lat, result.get("rps", float("nan"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cerebra.brain.bench", description=__doc__)
    p.add_argument("--requests", type=int, default=2000, help="sequential /act requests")
    p.add_argument("--seconds", type=float, default=10.0, help="wrk duration per run")
    p.add_argument("--connections", type=int, default=8)
    p.add_argument("--brain-arg", action="append", default=[], help="extra cerebra-brain flag (repeatable)")
    args = p.parse_args(argv)
    body = request_body()
    print(f"request body {len(body)} bytes", file=sys.stderr)
    proc, host, port = start_brain(args.brain_arg)
    try:
        seq = sequential(host, port, body, args.requests)
        rps, _, _ = wrk(host, port, body, args.seconds, args.connections)
        good = goodput(host, port, body, args.seconds, proc.pid)
        health, _ = health_under_load(host, port, body, args.seconds, args.connections)
    finally:
        proc.terminate()
        proc.wait(10)
    figures = {"rule_act_p50_ms": round(pct(seq, 50), 3), "rule_act_p99_ms": round(pct(seq, 99), 3),
               "rule_act_rps": round(rps, 1), "health_p99_ms_under_load": round(pct(health, 99), 3),
               "goodput_rps_8": round(good[8][0], 1), "goodput_rps_32": round(good[32][0], 1),
               "goodput_ratio_32_vs_8": round(good[32][0] / good[8][0], 3) if good[8][0] else 0.0,
               "cpu_us_per_ok_8": round(good[8][1]), "cpu_us_per_ok_32": round(good[32][1]),
               "brain_request_bytes": len(body)}
    print(f"sequential /act: p50 {figures['rule_act_p50_ms']} ms, p99 {figures['rule_act_p99_ms']} ms; "
          f"wrk -c{args.connections}: {figures['rule_act_rps']} req/s; /health p99 under load "
          f"{figures['health_p99_ms_under_load']} ms ({len(health)} probes); goodput -c8 {figures['goodput_rps_8']}, "
          f"-c32 {figures['goodput_rps_32']} req/s (ratio {figures['goodput_ratio_32_vs_8']})")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
