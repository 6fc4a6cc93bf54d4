"""`cerebra up` pieces that need no stack: argv wiring and the restart policy (with tiny stand-in processes)."""

from __future__ import annotations

import argparse
import json
import sys
import threading
from pathlib import Path

import pytest

from cerebra.cli import up, up_supervise
from cerebra.cli.procs import ServiceProcess


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    up.add_parser(p, "up")
    return p.parse_args(list(argv))


def test_argv_wiring_lockstep_no_brain_and_free_ports() -> None:
    args = parse("--sim-clock", "lockstep", "--backend", "none", "--scenario", "stage3", "--seed", "7",
                 "--brain-hz", "0.5", "--sim-port", "0", "--gateway-port", "0", "--sim-arg=--camera-hz=5")
    children = {c.svc.name: c for c in up.build_children(args)}
    assert list(children) == ["sim", "cerebellum", "gateway"]  # no brain
    sim = list(children["sim"].svc.argv)
    assert sim[sim.index("--clock") + 1] == "lockstep" and "--camera-hz=5" in sim
    assert sim[sim.index("--scenario") + 1] == "stage3" and sim[sim.index("--seed") + 1] == "7"
    assert sim[sim.index("--grpc-port") + 1] == "0"   # port 0: the sim binds one and says which
    # The sim says where it listens (its announce line): the services started after it are wired to that port.
    children["sim"].svc.ports.update({"grpc": 45001, "metrics": 45002})
    children["sim"].learn_ports()
    assert children["sim"].ports == {"grpc": 45001, "metrics": 45002}
    assert children["sim"].urls["grpc"] == "127.0.0.1:45001"
    children["cerebellum"].prepare()
    cb = list(children["cerebellum"].svc.argv)
    assert "--lockstep" in cb and cb[cb.index("--brain-url") + 1] == "" and cb[cb.index("--brain-hz") + 1] == "0.5"
    assert cb[cb.index("--sim-addr") + 1] == "127.0.0.1:45001"
    children["sim"].prepare()   # a restart binds the port it had
    assert list(children["sim"].svc.argv)[sim.index("--grpc-port") + 1] == "45001"
    children["gateway"].prepare()
    gw = list(children["gateway"].svc.argv)
    assert gw[gw.index("--sim-addr") + 1] == "127.0.0.1:45001"
    assert gw[gw.index("--cerebellum-addr") + 1] == f"127.0.0.1:{children['cerebellum'].ports['grpc']}"
    assert gw[gw.index("--port") + 1] == "0"
    assert children["gateway"].svc.env["GATEWAY_ROBOTS"] == ""


def test_default_ports_and_nav_brain() -> None:
    children = {c.svc.name: c for c in up.build_children(parse())}
    assert children["brain"].svc.argv[-2:] == ["--backend", "nav"]
    assert children["gateway"].urls["page"] == "http://127.0.0.1:8080/"
    assert children["sim"].ports == {"grpc": 50051, "metrics": 9101}
    assert children["cerebellum"].ports == {"grpc": 50052, "metrics": 9102}


def _child(code: str) -> up.Child:
    svc = ServiceProcess("flaky", [sys.executable, "-c", code])
    svc.start()
    return up.Child(svc, {"http": 1}, {"http": "x"}, ready_timeout_s=5)


def test_a_crash_looping_child_is_restarted_with_backoff_then_given_up(tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    args = parse("--restart-backoff", "0.05", "--max-restarts", "2", "--state-file", str(tmp_path / "s.json"))
    child = _child("import sys; sys.exit(3)")
    code = up_supervise.supervise([child], args, threading.Event())
    out = capsys.readouterr().out
    assert code == 1
    assert "flaky exited (code 3); restarting in 0.05 s (attempt 1/2)" in out
    assert "restarting in 0.1 s (attempt 2/2)" in out  # 0.05 doubled
    assert "after 2 restarts in a row; giving up" in out
    assert child.restarts == 2
    assert json.loads((tmp_path / "s.json").read_text())["services"]["flaky"]["restarts"] == 2


def test_no_restart_stops_at_the_first_death(capsys: pytest.CaptureFixture[str]) -> None:
    child = _child("import sys; sys.exit(4)")
    assert up_supervise.supervise([child], parse("--no-restart"), threading.Event()) == 1
    assert "--no-restart: stopping the stack" in capsys.readouterr().out


def test_a_restarted_child_keeps_running(capsys: pytest.CaptureFixture[str]) -> None:
    child = _child("import sys; sys.exit(5)")
    child.svc.argv = [sys.executable, "-c", "import time; time.sleep(30)"]  # the next start works
    stop = threading.Event()
    timer = threading.Timer(3.0, stop.set)
    timer.start()
    try:
        assert up_supervise.supervise([child], parse("--restart-backoff", "0.05"), stop) == 0
        assert child.restarts == 1 and child.svc.alive()
        assert "flaky restarted (pid" in capsys.readouterr().out
    finally:
        timer.cancel()
        child.svc.stop()


def test_a_sigstopped_child_is_restarted_once_its_probe_failed_long_enough(
        capsys: pytest.CaptureFixture[str]) -> None:
    import os
    import signal

    from cerebra.common.net import free_port
    from cerebra.common.polling import wait_until
    from cerebra.common.procs import http_answers

    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    server = (f"import http.server as h; h.ThreadingHTTPServer(('127.0.0.1', {port}), "
              "h.SimpleHTTPRequestHandler).serve_forever()")
    svc = ServiceProcess("web", [sys.executable, "-c", server], ready=lambda: http_answers(url, 0.5))
    svc.start()
    svc.wait_ready(20)
    child = up.Child(svc, {"http": port}, {"http": url}, ready_timeout_s=20, live=lambda: http_answers(url, 0.5))
    first_pid = svc.proc.pid if svc.proc else 0
    stop = threading.Event()
    supervisor = threading.Thread(target=up_supervise.supervise, daemon=True,
                                  args=([child], parse("--hang-restart-s", "1", "--restart-backoff", "0.05"), stop))
    supervisor.start()
    try:
        os.kill(first_pid, signal.SIGSTOP)
        wait_until(lambda: child.restarts == 1 and child.svc.alive() and http_answers(url, 0.5), 30,
                   "the stopped child to be replaced")
        assert child.svc.proc is not None and child.svc.proc.pid != first_pid
        stop.set()
        supervisor.join(30)  # let it finish reporting the restart
        out = capsys.readouterr().out
        assert f"web (pid {first_pid}) has not answered its health probe for 1 s; stopping it" in out
        assert "web hung; restarting in 0.05 s (attempt 1/5)" in out and "web restarted (pid" in out
        with pytest.raises(ProcessLookupError):
            os.kill(first_pid, 0)  # the stopped one is gone, not left behind
    finally:
        stop.set()
        supervisor.join(10)
        child.svc.stop()
