"""The one launcher (cerebra.common.procs.ServiceProcess): port 0 with the bound port read back, the output
kept for errors and for a failing test's report."""

from __future__ import annotations

import re
import socket
import sys

import pytest

from cerebra.common.procs import SIM_ANNOUNCE, ServiceProcess
from cerebra.testsupport.launcher import report_section

# Binds two ephemeral ports, says which the way cerebra-sim does, then serves the first one.
LISTENER = r'''
import socket, sys, time
a, b = socket.socket(), socket.socket()
a.bind(("127.0.0.1", 0)); a.listen(); b.bind(("127.0.0.1", 0))
print("starting", flush=True)
print(f"gRPC listening on 127.0.0.1:{a.getsockname()[1]} (NOT_SERVING while loading), "
      f"metrics on 127.0.0.1:{b.getsockname()[1]}", flush=True)
conn, _ = a.accept(); conn.sendall(b"hello"); time.sleep(30)
'''


def test_the_ports_a_service_bound_are_read_back_from_its_announce_line() -> None:
    svc = ServiceProcess("listener", [sys.executable, "-c", LISTENER], announce=SIM_ANNOUNCE).start()
    try:
        ports = svc.wait_ports(30)
        assert set(ports) == {"grpc", "metrics"} and ports["grpc"] != ports["metrics"]
        with socket.create_connection(("127.0.0.1", ports["grpc"]), timeout=10) as c:
            assert c.recv(5) == b"hello"   # the port read back is the one it serves
        section = report_section(since=len(ServiceProcess.started) - 1)
        assert "--- listener (pid" in section and "running" in section and "starting" in section
    finally:
        svc.stop(5)
    assert not svc.alive()


def test_a_service_that_exits_before_listening_is_an_error_with_its_output() -> None:
    svc = ServiceProcess("quitter", [sys.executable, "-c", "print('bad setting: x'); raise SystemExit(2)"],
                         announce=SIM_ANNOUNCE).start()
    with pytest.raises(RuntimeError, match=r"(?s)quitter exited with code 2 before listening.*bad setting: x"):
        svc.wait_ports(30)


def test_a_service_that_never_says_where_it_listens_times_out_naming_it() -> None:
    svc = ServiceProcess("mute", [sys.executable, "-c", "import time; print('up?', flush=True); time.sleep(30)"],
                         announce=re.compile(r"listening on (?P<http>\d+)")).start()
    try:
        with pytest.raises(TimeoutError, match=r"(?s)mute did not say where it listens.*up\?"):
            svc.wait_ports(1)
    finally:
        svc.stop(5)
