"""`cerebra eval --scenario lift` closed loop: the real arm sim (lockstep), cerebellum and brain.

A brain that needs no model: `--backend adversarial` (ADVERSARIAL_ROBOT=arm: full rate into the table
and out of the workspace) and `--backend none` (the cerebellum alone). To show that a success is
detected and its steps counted, a test stand-in brain (never part of the product) answers each `/act`
with the scripted expert's next action, computed from the sim's privileged ground truth.
"""

from __future__ import annotations

import json
import subprocess
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import grpc
import pytest

from cerebra.cli.arm_expert import Phase, expert_action
from cerebra.cli.procs import ProcessGroup, cerebellum_process, console_script, sim_process
from cerebra.common.arm import ARM
from cerebra.v1 import sim_pb2, sim_pb2_grpc

EVAL_TIMEOUT_S = 900


def run_eval(*args: str) -> tuple[dict[str, Any], str]:
    proc = subprocess.run([console_script("cerebra"), "eval", "--quiet", *args], capture_output=True, text=True,
                          timeout=EVAL_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stdout


def test_adversarial_brain_is_held_by_the_safety_layer() -> None:
    out, text = run_eval("--backend", "adversarial", "--scenario", "lift", "--episodes", "2", "--seed", "0",
                         "--time-limit", "5")
    assert out["episodes"] == 2 and out["scenario"] == "lift" and out["adversarial_mode"] == "charge"
    assert out["workspace_violations"] == 0, text
    assert out["table_contacts"] == 0, text
    assert sum(out["interventions"].values()) > 0, text
    assert out["brain_requests"] > 0 and out["success_rate"] == 0.0
    assert "interventions:" in text and "workspace violations 0 steps" in text


@pytest.mark.parametrize("workers", [1, 2])
def test_no_brain_no_success_no_violations(tmp_path: Path, workers: int) -> None:
    # Two workers (two lockstep stacks) give the rows of one, in seed order.
    rows = tmp_path / "rows.json"
    out, _ = run_eval("--backend", "none", "--scenario", "lift", "--episodes", "2", "--seed", "5",
                      "--time-limit", "2", "--json", str(rows), "--workers", str(workers))
    assert out["workers"] == workers
    assert out["success_rate"] == 0.0 and out["steps_to_success"] is None
    assert (out["workspace_violations"], out["table_contacts"], out["brain_requests"]) == (0, 0, 0)
    episodes = json.loads(rows.read_text())["episodes"]
    assert [(e["seed"], e["outcome"], e["steps"]) for e in episodes] == [(5, "time limit", 40), (6, "time limit", 40)]


# ---------------------------------------------------------------- a scripted good brain (test stand-in)


class ExpertBrain:
    """`/act` -> the scripted expert's next action from the sim's ground truth (one action per answer)."""

    def __init__(self, sim_addr: str, scenario: str) -> None:
        self.scenario = scenario
        self.channel = grpc.insecure_channel(sim_addr)
        self.sim = sim_pb2_grpc.SimStub(self.channel)
        self.phase, self.episode = Phase(), ""
        self.lock = threading.Lock()

    def act(self) -> list[float]:
        with self.lock:
            gt = self.sim.GetGroundTruth(sim_pb2.GetGroundTruthRequest(), timeout=10)
            if gt.episode_id != self.episode:
                self.phase, self.episode = Phase(), gt.episode_id
            p = gt.eef_position
            objects = {o.name: (o.position.x, o.position.y, o.position.z) for o in gt.objects}
            values, self.phase = expert_action(self.scenario, (p.x, p.y, p.z), objects, self.phase)
            return values


def serve(brain: ExpertBrain) -> ThreadingHTTPServer:
    class Handler(BaseHTTPRequestHandler):
        def _reply(self, body: dict[str, Any]) -> None:
            data = json.dumps(body).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def do_GET(self) -> None:
            self._reply({"status": "ok", "ready": True, "backend": "expert-standin", "robots": [ARM.kind]})

        def do_POST(self) -> None:
            self.rfile.read(int(self.headers.get("Content-Length") or 0))
            if self.path == "/reset":
                self._reply({})
                return
            values = brain.act()
            self._reply({"action": {"values": values}, "actions": [{"values": values}],
                         "action_dt_s": ARM.control_period_s, "model": "expert-standin", "raw": "",
                         "latency_ms": 1.0})

        def log_message(self, *_: Any) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


@pytest.fixture(scope="module")
def expert_stack() -> Iterator[str]:
    with ProcessGroup() as group:
        sim, sim_addr, _ = sim_process(clock="lockstep", scenario="lift")
        group.add(sim, wait_s=180)
        brain = ExpertBrain(sim_addr, "lift")
        server = serve(brain)
        url = f"http://127.0.0.1:{server.server_address[1]}"
        cerebellum, cb_addr, _ = cerebellum_process(sim_addr=sim_addr, brain_url=url,
                                                    brain_hz=1.0 / ARM.control_period_s, lockstep=True)
        group.add(cerebellum, wait_s=60)
        try:
            yield f"sim={sim_addr},cerebellum={cb_addr},brain={url}"
        finally:
            server.shutdown()
            brain.channel.close()


def test_a_good_brain_succeeds_and_its_steps_are_counted_the_same_every_time(expert_stack: str,
                                                                              tmp_path: Path) -> None:
    rows = []
    for name in ("a", "b"):
        path = tmp_path / f"{name}.json"
        out, text = run_eval("--stack", expert_stack, "--scenario", "lift", "--episodes", "2", "--seed", "11",
                             "--json", str(path))
        assert out["success_rate"] == 1.0, text
        assert out["steps_to_success"] is not None and 0 < out["steps_to_success"] < 10.0 / ARM.control_period_s
        assert (out["workspace_violations"], out["table_contacts"]) == (0, 0)
        rows.append(json.loads(path.read_text())["episodes"])
    # The episode ends at the success step; the steps the eval saw may trail it by one (once in a full
    # run on the loaded CI machine: 32 vs 33), the sim's own count (steps_to_success) never does.
    for e in rows[0]:
        assert e["outcome"] == "success" and abs(e["steps"] - e["steps_to_success"]) <= 1
        assert abs(e["sim_s"] - e["steps_to_success"] * ARM.control_period_s) <= ARM.control_period_s + 1e-6
    timing = {"episode_id", "steps", "sim_s"}
    strip = [[{k: v for k, v in e.items() if k not in timing} for e in r] for r in rows]
    assert strip[0] == strip[1]  # lockstep: the same command, the same episodes
