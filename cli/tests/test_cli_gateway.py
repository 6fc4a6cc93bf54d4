"""`cerebra up` (real sim, rule brain, cerebellum, gateway as processes) and `cerebra send/stop/status` against it.

The tests run in file order: the last one stops the stack with SIGTERM.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from cerebra.cli.main import main
from cerebra.cli.procs import console_script, free_port, wait_until

TOKEN = "cli-s3cret"


@dataclass
class Up:
    proc: subprocess.Popen
    state_file: Path
    log_file: Path

    def state(self) -> dict[str, Any]:
        return json.loads(self.state_file.read_text())

    def log(self) -> str:
        return self.log_file.read_text(errors="replace")




@pytest.fixture(scope="module")
def up() -> Iterator[Up]:
    folder = Path(tempfile.mkdtemp(prefix="cerebra-up-test-"))
    state, log = folder / "state.json", folder / "up.log"
    argv = [console_script("cerebra"), "up", "--backend", "rule", "--state-file", str(state),
            "--gateway-token", TOKEN, "--brain-hz", "1", "--scenario", "stage1", "--seed", "3",
            "--restart-backoff", "0.5"]
    for flag in ("--sim-port", "--sim-metrics-port", "--brain-port", "--cerebellum-port",
                 "--cerebellum-metrics-port", "--gateway-port"):
        argv += [flag, "0"]   # each service binds a free port; `up` reads it back into the state file
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
    with open(log, "w") as out:
        proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    u = Up(proc, state, log)
    try:
        wait_until(lambda: state.exists() or proc.poll() is not None, 150, "cerebra up to be healthy")
        assert proc.poll() is None, u.log()
        yield u
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def gateway_env(up: Up, monkeypatch: pytest.MonkeyPatch) -> str:
    url = up.state()["gateway_url"]
    monkeypatch.setenv("GATEWAY_URL", url)
    monkeypatch.setenv("GATEWAY_TOKEN", TOKEN)
    return url


def test_up_starts_every_service_healthy_and_writes_state(up: Up) -> None:
    st = up.state()
    assert set(st["services"]) == {"sim", "brain", "cerebellum", "gateway"}
    assert all(s["alive"] and s["pid"] > 0 and s["restarts"] == 0 for s in st["services"].values())
    h = httpx.get(f"{st['gateway_url']}/health", timeout=10).json()
    assert h["ready"] is True
    assert httpx.get(st["services"]["brain"]["urls"]["health"], timeout=10).json()["backend"] == "rule"
    assert "cerebra_sim_" in httpx.get(st["services"]["sim"]["urls"]["metrics"], timeout=10).text
    assert "--seed" in st["services"]["sim"]["argv"] and "--brain-hz" in st["services"]["cerebellum"]["argv"]
    log = up.log()
    assert "       sim | " in log and "   gateway | " in log and "ready. page http://" in log


def test_cli_send_status_stop(gateway_env: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = cli(capsys, "send", "go", "to", "the", "white", "cylinder")
    assert code == 0 and "'go to the white cylinder'" in out

    def brain_in_charge() -> str | None:
        code, out, _ = cli(capsys, "status")
        return out if code == 0 and "decision     BRAIN" in out else None

    screen = wait_until(brain_in_charge, 30, "the rule brain to take over")
    assert screen is not None
    out = screen
    assert "instruction  go to the white cylinder" in out and "model        rule:" in out
    assert "lidar min    front" in out and "sim          connected" in out
    assert "brain asks   ok " in out and "ALERT" not in out  # every request by outcome; nothing firing

    code, out, _ = cli(capsys, "status", "--json", "--robot", "default")
    s = json.loads(out)
    assert code == 0 and s["instruction"] == "go to the white cylinder" and s["brain_latency_ms"] > 0

    code, out, _ = cli(capsys, "stop")
    assert code == 0 and "stopping" in out
    wait_until(lambda: json.loads(cli(capsys, "status", "--json")[1])["source"] == "stop", 10, "stop")
    code, out, _ = cli(capsys, "status")
    assert "(none: robot stopped)" in out and "decision     STOP" in out


def test_cli_send_wait_follows_the_task_to_its_end(gateway_env: str, capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's target: `send --wait` exits 0 when the brain arrives, non-zero with the reason otherwise."""
    code, out, _ = cli(capsys, "send", "--wait", "--time-limit", "90", "go", "to", "the", "white", "cylinder")
    assert code == 0, out
    lines = out.splitlines()
    assert any(" running, " in line for line in lines[1:-1]), out
    assert " succeeded, " in lines[-1] and "target reached" in lines[-1] and lines[-1].endswith("(brain)"), out
    code, out, _ = cli(capsys, "send", "--wait", "--time-limit", "1.5", "turn", "left")
    assert code == 2 and out.splitlines()[-1].endswith(": time limit (time_limit)"), out


def test_cli_status_shows_firing_alerts(gateway_env: str, capsys: pytest.CaptureFixture[str]) -> None:
    alert = {"status": "firing", "labels": {"alertname": "CerebraBrainFailing", "severity": "critical"},
             "annotations": {"summary": "most brain requests fail"}, "startsAt": "2026-12-15T13:00:00Z",
             "fingerprint": "cli-test"}
    note = {"version": "4", "status": "firing", "alerts": [alert]}
    headers = {"Authorization": f"Bearer {TOKEN}"}
    assert httpx.post(f"{gateway_env}/alerts/webhook", json=note, headers=headers, timeout=10).status_code == 200
    try:
        code, out, _ = cli(capsys, "status")
        assert code == 0
        assert out.splitlines()[0] == ("ALERT        CRITICAL CerebraBrainFailing: most brain requests fail"
                                       "   (since 2026-12-15T13:00:00Z)")
    finally:
        resolved = {**note, "status": "resolved", "alerts": [{**alert, "status": "resolved"}]}
        httpx.post(f"{gateway_env}/alerts/webhook", json=resolved, headers=headers, timeout=10)
    code, out, _ = cli(capsys, "status")
    assert code == 0 and "ALERT" not in out


def test_cli_errors_are_clear(gateway_env: str, capsys: pytest.CaptureFixture[str],
                              monkeypatch: pytest.MonkeyPatch) -> None:
    code, _, err = cli(capsys, "send", "   ")
    assert code == 1 and "422" in err and "empty" in err
    code, _, err = cli(capsys, "status", "--robot", "r9")
    assert code == 1 and "404" in err and "r9" in err
    monkeypatch.delenv("GATEWAY_TOKEN")
    code, _, err = cli(capsys, "send", "go")
    assert code == 1 and "401" in err and "GATEWAY_TOKEN" in err
    code, _, err = cli(capsys, "status", "--url", f"http://127.0.0.1:{free_port()}")
    assert code == 3 and "cannot reach the gateway" in err


def test_cli_status_watch_refreshes(gateway_env: str) -> None:
    # SIGINT back to its default in the child: a test run started in the background (nohup, `&`)
    # passes SIGINT on as ignored, and the CLI would then never see the Ctrl-C this test sends.
    proc = subprocess.Popen([console_script("cerebra"), "status", "--watch", "--json", "--interval", "0.2"],
                            stdout=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout is not None
        lines = [json.loads(proc.stdout.readline()) for _ in range(3)]
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(10)
    assert all("source" in s for s in lines)
    assert lines[-1]["loop"]["ticks"] > lines[0]["loop"]["ticks"]  # live, not a cached copy


def test_up_restarts_a_killed_child_and_updates_state(up: Up) -> None:
    before = up.state()["services"]["brain"]
    os.kill(before["pid"], signal.SIGKILL)

    def restarted() -> dict | None:
        b = up.state()["services"]["brain"]
        return b if b["restarts"] == 1 and b["alive"] and b["pid"] != before["pid"] else None

    after = wait_until(restarted, 60, "the brain to be restarted")
    assert after is not None
    assert after["ports"] == before["ports"]  # same port: the cerebellum finds it again
    assert httpx.get(after["urls"]["health"], timeout=10).status_code == 200
    assert "brain exited (code -9); restarting in" in up.log() and "brain restarted" in up.log()


def test_a_cerebellum_killed_mid_task_ends_it_interrupted(up: Up, gateway_env: str,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = cli(capsys, "send", "--id", "killed-task", "explore the arena")
    assert code == 0
    headers = {"Authorization": f"Bearer {TOKEN}"}
    wait_until(lambda: httpx.get(f"{gateway_env}/tasks/killed-task", headers=headers, timeout=10).json()["state"]
               == "running", 30, "the task to run")
    before = up.state()["services"]["cerebellum"]
    os.kill(before["pid"], signal.SIGKILL)

    def answered() -> dict | None:
        r = httpx.get(f"{gateway_env}/tasks/killed-task", headers=headers, timeout=10)
        return r.json() if r.status_code == 200 and r.json()["state"] != "running" else None

    t = wait_until(answered, 90, "the restarted cerebellum to answer for the task")
    # `up` writes its state file once it has seen the new cerebellum healthy: a moment after it answers.
    wait_until(lambda: up.state()["services"]["cerebellum"]["restarts"] == 1, 30, "the state file to count it")
    assert t["state"] == "interrupted" and t["done_by"] == "restart" and "restarted" in t["reason"]
    status = httpx.get(f"{gateway_env}/status", headers=headers, timeout=10).json()
    assert status["instruction"] is None and status["task"]["id"] == "killed-task"


def test_up_sigterm_stops_the_robot_first_then_everything(up: Up, gateway_env: str,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert cli(capsys, "send", "explore the arena")[0] == 0
    pids = [s["pid"] for s in up.state()["services"].values()]
    up.proc.send_signal(signal.SIGTERM)
    assert up.proc.wait(60) == 0
    log = up.log()
    assert log.index("robot stopped (instruction cleared)") < log.index("stopping gateway, cerebellum")
    assert log.index("Finished server process") < log.rindex("cerebellum | ")  # gateway gone before the cerebellum
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert not up.state_file.exists()
