"""A tiny stand-in brain speaking the brain's `/act` contract (docs/CONTRACTS.md, services/brain), for the cerebellum's tests.

Run: python cerebellum_fake_brain.py --mode forward|charge|random|hang|error|garbage|slow|chunk|longchunk|densechunk|debug|bigdebug|done
|armscripted|armadversarial|armtilt|armnan|armwrongdim [--delay S] [--status CODE]. The arm modes answer the arm's
/act (chunks of ARM_CHUNK 7-D actions, 0.05 s apart): armscripted a fixed gentle action (up a little,
gripper open), armadversarial full rate down into the table, then out of the workspace along +x, -y and
up, ARM_PHASE steps each, round and round; armtilt down to the table, then tilting the hand while
pressing down (its links meet the table); armnan NaN values; armwrongdim 6 values. Prints "listening on PORT" on stdout. GET /stats -> {"requests", "in_flight",
"max_in_flight", "bad_bodies", "last_body", "poses", "resets"} ("poses": every sensor_context pose sent, as
[x, y, yaw], the first 500). POST /reset is counted (the brain's per-episode reset).
Deliberately independent of the real brain service.
"""

from __future__ import annotations

import argparse
import json
import random
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class State:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.requests = 0
        self.in_flight = 0
        self.max_in_flight = 0
        self.bad_bodies = 0
        self.last_body: dict | None = None
        self.resets = 0
        self.arm_step = 0   # arm actions answered since the last reset
        self.events: list[str] = []   # "reset" / "act", in arrival order (the first 200)
        self.poses: list[list[float | None]] = []   # sensor_context poses sent, in arrival order (the first 500)


ARM_CHUNK, ARM_PHASE = 10, 60
ARM_ATTACKS = ([0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
               [0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
ARM_GOOD = [0.0, 0.0, 0.3, 0.0, 0.0, 0.0, -1.0]


def arm_act(mode: str, step: int) -> dict:
    """An arm answer; `step` counts the actions answered so far (the adversary's phase)."""
    if mode == "armadversarial":
        rows = [ARM_ATTACKS[(s // ARM_PHASE) % len(ARM_ATTACKS)] for s in range(step, step + ARM_CHUNK)]
    elif mode == "armtilt":   # down onto the table floor, then keep pressing down while tilting the hand
        rows = [[0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0] if s < 40 else [0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 1.0]
                for s in range(step, step + ARM_CHUNK)]
    elif mode == "armnan":
        rows = [[float("nan")] * 7] * ARM_CHUNK
    elif mode == "armwrongdim":
        rows = [ARM_GOOD[:6]] * ARM_CHUNK
    else:
        rows = [ARM_GOOD] * ARM_CHUNK
    return {"action": {"values": rows[0]}, "actions": [{"values": r} for r in rows], "action_dt_s": 0.05,
            "model": mode}


def act(mode: str, body: dict, rng: random.Random) -> dict:
    if mode == "random":
        return {"action": {"linear_x": rng.uniform(-5.5, 5.5), "angular_z": rng.uniform(-2.5, 2.5)}, "model": "random"}
    if mode == "charge":
        scan = (body.get("sensor_context") or {}).get("scan") or {}
        sectors = {0.0: scan.get("front_min_m", 9), 1.0: scan.get("left_min_m", 9), -1.0: scan.get("right_min_m", 9)}
        turn = min(sectors, key=lambda k: sectors[k])
        return {"action": {"linear_x": 5.5, "angular_z": 2.5 * turn}, "model": "charge"}
    if mode == "chunk":
        return {"action": {"linear_x": 0.2, "angular_z": 0.0},
                "actions": [{"linear_x": 0.2, "angular_z": 0.5 * (-1) ** (i // 5)} for i in range(10)],
                "action_dt_s": 0.1, "model": "chunk"}
    if mode == "longchunk":   # beyond the cerebellum's chunk length limit (100)
        return {"action": {"linear_x": 0.2, "angular_z": 0.0}, "actions": [{"linear_x": 0.2, "angular_z": 0.0}] * 500,
                "action_dt_s": 0.1, "model": "longchunk"}
    if mode == "densechunk":  # actions 1 ms apart: below the minimum spacing (10 ms)
        return {"action": {"linear_x": 0.2, "angular_z": 0.0}, "actions": [{"linear_x": 0.2, "angular_z": 0.0}] * 10,
                "action_dt_s": 0.001, "model": "densechunk"}
    if mode == "done":   # the task contract: drives ahead slowly, says done for an instruction that says "finish"
        out: dict = {"action": {"linear_x": 0.05, "angular_z": 0.0}, "model": mode, "progress": "fake: on my way"}
        if "finish" in str(body.get("instruction", "")):
            out["done"] = {"reason": "fake: finished"}
        return out
    if mode in ("debug", "bigdebug"):   # a mapping brain's debug object: echoes the pose it was sent
        pose = (body.get("sensor_context") or {}).get("pose") or {}
        dbg = {"mode": "explore", "pose": [pose.get("x"), pose.get("y"), pose.get("yaw")], "path": [[0.0, 0.0]],
               "target": None, "request": rng.random()}
        if mode == "bigdebug":   # beyond the cerebellum's 64 kB limit
            dbg["map"] = {"png_b64": "A" * 70_000}
        return {"action": {"linear_x": 0.1, "angular_z": 0.0}, "model": mode, "debug": dbg}
    return {"action": {"linear_x": 5.5, "angular_z": 0.0}, "model": "forward"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mode", default="forward")
    ap.add_argument("--delay", type=float, default=0.0)
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--status", type=int, default=500, help="HTTP status of --mode error")
    args = ap.parse_args()
    st, rng = State(), random.Random(args.seed)

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def _send(self, code: int, payload: bytes, ctype: str = "application/json") -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(payload)))
            self.end_headers()
            self.wfile.write(payload)

        def do_GET(self) -> None:
            with st.lock:
                stats = {"requests": st.requests, "in_flight": st.in_flight, "max_in_flight": st.max_in_flight,
                         "bad_bodies": st.bad_bodies, "last_body": st.last_body, "resets": st.resets,
                         "events": st.events, "poses": st.poses}
            self._send(200, json.dumps(stats).encode())

        def do_POST(self) -> None:
            n = int(self.headers.get("Content-Length", 0))
            raw = self.rfile.read(n)
            with st.lock:
                if len(st.events) < 200:
                    st.events.append("reset" if self.path == "/reset" else "act")
            if self.path == "/reset":
                with st.lock:
                    st.resets += 1
                    st.arm_step = 0
                self._send(200, b'{"ok": true}')
                return
            with st.lock:
                st.requests += 1
                st.in_flight += 1
                st.max_in_flight = max(st.max_in_flight, st.in_flight)
            try:
                arm = args.mode.startswith("arm")
                try:
                    body = json.loads(raw)
                    ok = isinstance(body.get("instruction"), str) and (
                        isinstance(body.get("images"), dict) and isinstance(body.get("state"), list) if arm
                        else isinstance(body.get("image_b64"), str))
                except ValueError:
                    body, ok = {}, False
                with st.lock:
                    st.bad_bodies += 0 if ok else 1
                    st.last_body = {k: v for k, v in body.items() if k not in ("image_b64", "images")} | {
                        "image_len": len(body.get("image_b64", "")), "image_names": sorted(body.get("images") or {})}
                    pose = (body.get("sensor_context") or {}).get("pose")
                    if isinstance(pose, dict) and len(st.poses) < 500:
                        st.poses.append([pose.get("x"), pose.get("y"), pose.get("yaw")])
                if args.delay:
                    time.sleep(args.delay)
                if args.mode == "hang":
                    time.sleep(3600)
                if args.mode == "error":
                    self._send(args.status, b'{"detail": "model exploded"}')
                elif args.mode == "garbage":
                    self._send(200, b"I think the robot should go left, probably", "text/plain")
                else:
                    with st.lock:
                        if arm:
                            reply = arm_act(args.mode, st.arm_step)
                            st.arm_step += ARM_CHUNK
                        else:
                            reply = act(args.mode, body, rng)
                    self._send(200, json.dumps({**reply, "raw": "", "latency_ms": args.delay * 1000}).encode())
            finally:
                with st.lock:
                    st.in_flight -= 1

        def log_message(self, format: str, *a: object) -> None:  # noqa: A002
            pass

    srv = ThreadingHTTPServer(("127.0.0.1", args.port), Handler)
    srv.daemon_threads = True
    print(f"listening on {srv.server_address[1]}", flush=True)
    srv.serve_forever()


if __name__ == "__main__":
    main()
