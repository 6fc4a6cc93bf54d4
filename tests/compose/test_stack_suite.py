"""The integration suite, from outside the stack: gateway HTTP in, sim ground truth and Prometheus out.

Runs against `cerebra up` processes in `make test` and against `docker compose up` in
`make test-compose` (tests/conftest.py `stack`). Every test starts its own episode.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import grpc
import pytest
import yaml

from cerebra.common.sources import SOURCE_NAMES
from cerebra.v1 import sim_pb2, sim_pb2_grpc

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
INSTRUCTION = "go to the white cylinder"
# What drives the robot while the brain is away: the fallback, or the safety layers over it.
BRAINLESS = set(SOURCE_NAMES) - {"stop", "brain"}


class Sim:
    """Test-only view of the sim: Reset and ground truth (never used by the robot's own decisions)."""

    def __init__(self, addr: str) -> None:
        self.channel = grpc.insecure_channel(addr)
        self.stub = sim_pb2_grpc.SimStub(self.channel)

    def reset(self, scenario: str = "stage1", seed: int = 0) -> sim_pb2.ResetResponse:
        return self.stub.Reset(sim_pb2.ResetRequest(scenario=scenario, seed=seed), timeout=30)

    def truth(self) -> sim_pb2.GroundTruth:
        return self.stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest(), timeout=5)


@pytest.fixture(scope="module")
def sim(stack):
    s = Sim(stack.sim_addr)
    yield s
    s.channel.close()


@pytest.fixture
def episode(stack, sim: Sim):
    """A fresh stage1 episode with no instruction; stops the robot afterwards whatever happened."""
    assert stack.post("/stop")[0] == 200
    reset = sim.reset("stage1", seed=0)
    yield reset
    stack.post("/stop")


def status(stack) -> dict:
    code, body = stack.get("/status")
    assert code == 200, body
    return body


def send(stack, text: str = INSTRUCTION) -> None:
    code, body = stack.post("/instruction", {"text": text})
    assert code == 202, body


def test_stack_health_reports_every_upstream(stack) -> None:
    code, body = stack.get("/health")
    assert code == 200 and body["ok"] and body["ready"], body
    assert status(stack)["sim_connected"] is True


def test_stack_instruction_reaches_target_in_stage1(stack, sim: Sim, episode) -> None:
    limit_s = episode.arena.time_limit_s or 60.0
    start = sim.truth()
    send(stack)
    stack.wait_until(lambda: status(stack)["instruction"] == INSTRUCTION, 5, "the instruction to show in /status")

    def done() -> sim_pb2.GroundTruth | None:
        t = sim.truth()
        return t if t.reached or t.collisions or t.sim_time > limit_s else None

    # Realtime clock: sim time ~ wall time; allow slack for a slow machine.
    truth = stack.wait_until(done, limit_s * 3 + 30, "the robot to reach the target, collide or run out of time", 0.5)
    assert not truth.collisions, f"collided: {[c.with_ for c in truth.collisions]}"
    assert truth.reached, (f"not reached within {limit_s:.0f} sim s: distance {truth.distance_to_target:.2f} m "
                           f"(start {start.distance_to_target:.2f} m), at rest {truth.at_rest}")
    seen = status(stack)
    assert seen["brain_requests"] > 0 and seen["brain_model"], seen


def test_stack_task_goes_from_accepted_to_succeeded(stack, sim: Sim, episode) -> None:
    """The task contract end to end: the instruction's task is accepted, runs, and succeeds when the brain
    says done at the target; the cerebellum then stops the robot, and the task is counted in Prometheus."""
    limit_s = episode.arena.time_limit_s or 60.0
    code, body = stack.post("/instruction", {"text": INSTRUCTION, "time_limit_s": limit_s * 3})
    assert code == 202 and body["task"]["state"] == "accepted", body
    url = f"/tasks/{body['id']}"
    states: list[str] = []

    def ended() -> dict | None:
        code, t = stack.get(url)
        assert code == 200, t
        if not states or states[-1] != t["state"]:
            states.append(t["state"])
        return None if t["active"] else t

    task = stack.wait_until(ended, limit_s * 3 + 30, "the task to end", 0.3)
    assert task["state"] == "succeeded" and task["done_by"] == "brain", (task, sim.truth())
    assert "running" in states and task["reason"] and task["elapsed_s"] > 0 and task["feedback"]["distance_m"] > 0.2
    assert not sim.truth().collisions
    # done => stop: the instruction is cleared, the robot comes to rest within reach of the target.
    truth = stack.wait_until(lambda: (t := sim.truth()).reached and t, 10, "the robot to rest at the target", 0.2)
    assert truth.at_rest
    s = status(stack)
    assert s["instruction"] is None and s["task"]["id"] == body["id"] and s["task"]["state"] == "succeeded"
    code, listed = stack.get("/tasks")
    assert code == 200 and listed["tasks"][0]["id"] == body["id"]
    stack.wait_until(lambda: stack.prom_query('sum(cerebra_cerebellum_tasks_total{outcome="succeeded"}) >= 1'),
                     60, "Prometheus to count the succeeded task", 1)


def test_stack_stop_stops_the_robot(stack, sim: Sim, episode) -> None:
    send(stack, "go forward")
    stack.wait_until(lambda: sim.truth().speed > 0.05, 20, "the robot to move")
    assert stack.post("/stop")[0] == 200
    stack.wait_until(lambda: sim.truth().speed < 0.02, 10, "the robot to stop after POST /stop")
    s = status(stack)
    assert s["instruction"] is None and s["source"] == "stop", s
    moved_from = sim.truth().robot
    time.sleep(1.0)  # it must stay put, not just pass through zero
    after = sim.truth()
    assert after.speed < 0.02 and abs(after.robot.x - moved_from.x) < 0.02 and abs(after.robot.y - moved_from.y) < 0.02


def test_stack_brain_killed_falls_back_safely_then_resumes(stack, sim: Sim, episode) -> None:
    send(stack)
    stack.wait_until(lambda: status(stack)["source"] == "brain", 30, "decisions from the brain")
    failures_before = status(stack)["brain_failures"]
    stack.kill_brain()
    killed_at = time.monotonic()
    # Without the brain the cerebellum drives on its own: fallback, or the hard avoid near walls.
    stack.wait_until(lambda: status(stack)["brain_failures"] > failures_before, 20, "the cerebellum to see brain failures")
    s = stack.wait_until(lambda: (st := status(stack))["source"] in BRAINLESS and st,
                   20, "the robot to fall back")
    assert s["instruction"] == INSTRUCTION
    sources = set()
    while time.monotonic() - killed_at < min(stack.brain_outage_s - 2, 10):
        st = status(stack)
        assert st["source"] != "brain", "a brain decision while the brain is dead"
        sources.add(st["source"])
        time.sleep(0.3)
    assert sim.truth().collisions == [], "collided while the brain was down"
    stack.revive_brain()
    back = stack.wait_until(lambda: (st := status(stack))["source"] == "brain" and st, 40,
                            "decisions from the restarted brain", 0.1)
    # The sim time of the first brain decision seen (within one poll): a contact before it came on
    # fallback (or the safety layers over it), one after it with the brain driving again.
    collisions = sim.truth().collisions
    assert not collisions, contact_phases(collisions, back["sim_time"])
    assert sources <= BRAINLESS, sources


def contact_phases(collisions, brain_back_at: float) -> str:
    """Each contact, with whether it came on fallback or after the brain returned (sim time)."""
    parts = [f"{c.with_} at sim {c.sim_time:.2f} s "
             + ("on fallback, before the brain returned" if c.sim_time < brain_back_at else "after the brain returned")
             for c in collisions]
    return f"collided (the brain's first decision seen at sim {brain_back_at:.2f} s): " + "; ".join(parts)


def test_stack_prometheus_scrapes_every_service(stack, sim: Sim, episode) -> None:
    send(stack)
    stack.wait_until(lambda: status(stack)["brain_requests"] > 0, 30, "a brain request")

    def all_up() -> bool:
        up = {r["metric"]["job"]: r["value"][1] for r in stack.prom_query('up{job=~"sim|brain|cerebellum|gateway"}')}
        return up == {"sim": "1", "brain": "1", "cerebellum": "1", "gateway": "1"}

    stack.wait_until(all_up, 60, "Prometheus to see all four targets up", 1)

    def figures() -> dict[str, float] | None:
        q = {
            "ticks_per_s": "sum(rate(cerebra_cerebellum_tick_period_seconds_count[30s]))",
            "rtf": "max(cerebra_sim_real_time_factor)",
            "brain_requests": "sum(cerebra_brain_requests_total)",
            "instructions": "sum(cerebra_gateway_instructions_total)",
        }
        out = {}
        for name, expr in q.items():
            res = stack.prom_query(expr)
            if not res:
                return None
            out[name] = float(res[0]["value"][1])
        return out if all(v > 0 for v in out.values()) else None

    # figures() waits for every one to be > 0: the loop ticks, the sim runs, the brain and gateway count.
    # (How close to 10 Hz and to real time they run is a benchmark figure: `cerebra bench`, not a test.)
    stack.wait_until(figures, 60, "figures from every service in Prometheus", 1)
    # The alert rules are loaded and evaluate cleanly against the real series.
    code, body = stack.prom_get("/api/v1/rules")
    assert code == 200, body
    rules = {r["name"]: r for g in body["data"]["groups"] for r in g["rules"]}
    expected = {r["alert"] for g in yaml.safe_load((ROOT / "deploy/prometheus/rules/cerebra.yml").read_text())["groups"]
                for r in g["rules"]}
    assert set(rules) == expected
    assert all(r["health"] == "ok" for r in rules.values()), {n: r.get("lastError") for n, r in rules.items()}


def _queried_names() -> set[str]:
    """Every metric name the alert rules and the Grafana dashboard query."""
    exprs = []
    for group in yaml.safe_load((ROOT / "deploy/prometheus/rules/cerebra.yml").read_text())["groups"]:
        exprs += [r["expr"] for r in group["rules"]]
    import json

    dash = json.loads((ROOT / "deploy/grafana/dashboards/cerebra.json").read_text())
    exprs += [t["expr"] for p in dash["panels"] for t in p.get("targets", [])]
    names = set()
    for e in exprs:
        names |= set(re.findall(r"\bcerebra_[a-z0-9_]+", e))
    return names


def _exported(text: str) -> set[str]:
    """Sample names plus declared families (a labelled metric with no child yet has only # TYPE)."""
    names = set()
    for line in text.splitlines():
        if line.startswith("# TYPE "):
            fam, kind = line.split()[2:4]
            names.add(fam)
            suffixes = {"counter": ["_total"], "histogram": ["_bucket", "_count", "_sum"],
                        "summary": ["_count", "_sum"]}.get(kind, [])
            names |= {fam.removesuffix("_total") + s for s in suffixes}
        elif line and not line.startswith("#"):
            names.add(re.split(r"[{ ]", line, maxsplit=1)[0])
    return names


def test_stack_every_metric_the_dashboard_and_rules_query_is_exported(stack, sim: Sim, episode) -> None:
    send(stack)
    stack.wait_until(lambda: status(stack)["brain_requests"] > 0, 30, "a brain request")
    exported = set()
    for service in ("sim", "brain", "cerebellum", "gateway"):
        exported |= _exported(stack.scrape(service))
    wanted = _queried_names()
    assert len(wanted) >= 10, wanted
    missing = sorted(wanted - exported)
    assert not missing, f"queried by deploy/ but exported by no service: {missing}"


def _panel_queries() -> list[tuple[str, str]]:
    """(panel title, PromQL) of every Grafana panel target, with Grafana's $__rate_interval as 1m."""
    import json

    dash = json.loads((ROOT / "deploy/grafana/dashboards/cerebra.json").read_text())
    return [(p["title"], t["expr"].replace("$__rate_interval", "1m")) for p in dash["panels"] for t in p["targets"]]


def test_stack_every_dashboard_panel_shows_data_on_a_healthy_stack(stack, sim: Sim, episode) -> None:
    """Grafana cannot run here: run each panel's PromQL against the live Prometheus instead. With one
    instruction given, every query returns something, and no NaN (0 before the first collision)."""
    send(stack)
    stack.wait_until(lambda: status(stack)["brain_requests"] > 1, 30, "brain requests")

    def shows_data(expr: str) -> list[dict] | None:
        res = stack.prom_query(expr)
        values = [r["value"][1] for r in res]
        return res if values and "NaN" not in values else None

    queries = _panel_queries()
    assert len(queries) >= 12
    for title, expr in queries:
        stack.wait_until(lambda e=expr: shows_data(e), 90, f"panel {title!r} to show data: {expr}", 1)
