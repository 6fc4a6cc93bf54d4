"""`cerebra-brain`: validate settings and the backend's configuration, bind, load, serve.

With BRAIN_WORKERS > 1 (the default for the stateless rule backend: one per CPU) the parent
binds the port, forks that many server processes sharing it and supervises them: one Python
process per core, since one process's threads contend for a single interpreter lock. Metrics
are then kept in per-process files (prometheus_client's multiprocess mode) and /metrics, from
any worker, reports the sum.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading

from cerebra.brain.backends import make_policy
from cerebra.brain.policy import ConfigError, Policy
from cerebra.brain.settings import BrainSettings
from cerebra.common.logs import setup_logging
from cerebra.common.settings import load_settings
from cerebra.common.shutdown import exit_zero_on_sigterm

MULTIPROC_ENV = "PROMETHEUS_MULTIPROC_DIR"
PR_SET_PDEATHSIG = 1


def bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def available_cpus(cpu_max: str = "/sys/fs/cgroup/cpu.max") -> int:
    """CPUs this process may use: its affinity, capped by a cgroup v2 CPU quota (a container's
    `limits.cpu`, which the affinity mask does not show)."""
    cpus = len(os.sched_getaffinity(0))
    try:
        quota, period = open(cpu_max).read().split()[:2]
    except (OSError, ValueError):
        return max(1, cpus)
    if quota != "max" and int(period) > 0:
        cpus = min(cpus, math.ceil(int(quota) / int(period)))
    return max(1, cpus)


def worker_count(settings: BrainSettings, policy: Policy) -> int:
    """BRAIN_WORKERS resolved: auto = one per usable CPU for a stateless backend, else 1."""
    if settings.workers == 0:
        return available_cpus() if policy.stateless else 1
    if settings.workers > 1 and not policy.stateless:
        raise ConfigError(f"BRAIN_WORKERS (--workers) = {settings.workers}: backend {policy.backend} keeps a model "
                          "or episode state per process; only the rule backend runs in several processes")
    return settings.workers


def serve(settings: BrainSettings, policy: Policy, sock: socket.socket, workers: int = 1) -> int:
    """Load the backend and serve on `sock` until SIGTERM/SIGINT (uvicorn's handlers)."""
    import uvicorn

    from cerebra.brain.app import BrainRuntime, create_app

    rt = BrainRuntime(settings, policy, workers=workers)
    config = uvicorn.Config(create_app(rt), loop="uvloop", http="httptools", access_log=False, log_level="warning",
                            lifespan="off", timeout_keep_alive=30)
    server = uvicorn.Server(config)

    def load() -> None:
        rt.load()
        if rt.error:
            server.should_exit = True

    threading.Thread(target=load, name="brain-load", daemon=True).start()
    server.run(sockets=[sock])
    rt.executor.shutdown(wait=False, cancel_futures=True)
    if rt.error:
        print(f"cerebra-brain: backend {policy.backend} failed to load: {rt.error}", file=sys.stderr)
        return 1
    return 0


def supervise(settings: BrainSettings, policy: Policy, sock: socket.socket, workers: int) -> int:
    """Fork `workers` server processes on the shared socket; stop them all on SIGTERM/SIGINT or when
    one exits (an orchestrator restarts the container). Returns the first failing worker's code."""
    metrics_dir = tempfile.mkdtemp(prefix="cerebra-brain-metrics-")
    os.environ[MULTIPROC_ENV] = metrics_dir   # read when a worker first imports prometheus_client
    if "prometheus_client" in sys.modules:
        raise RuntimeError("prometheus_client was imported before the workers were forked")
    pids: list[int] = []
    parent = os.getpid()
    for _ in range(workers):
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                _die_with(parent)
                code = serve(settings, policy, sock, workers)
            except SystemExit as stopped:   # SIGTERM after (or before) a graceful shutdown
                code = stopped.code if isinstance(stopped.code, int) else 1
            finally:
                os._exit(code)
        pids.append(pid)
    stopping = False

    def stop(*_: object) -> None:
        nonlocal stopping
        stopping = True
        for p in pids:
            try:
                os.kill(p, signal.SIGTERM)
            except ProcessLookupError:
                pass

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    code = 0
    from prometheus_client import multiprocess

    while pids:
        try:
            pid, status = os.wait()
        except ChildProcessError:
            break
        if pid not in pids:
            continue
        pids.remove(pid)
        multiprocess.mark_process_dead(pid, metrics_dir)
        exit_code = os.waitstatus_to_exitcode(status)
        if not stopping:
            code = code or exit_code or 1
            print(f"cerebra-brain: worker {pid} exited ({exit_code}); stopping the others", file=sys.stderr)
            stop()
    shutil.rmtree(metrics_dir, ignore_errors=True)
    return code


def _die_with(parent: int) -> None:
    """A worker gets SIGTERM when the supervisor dies, even by SIGKILL (Linux), so no orphan keeps the port."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:   # it died before prctl took effect
        os._exit(1)


def main(argv: list[str] | None = None) -> int:
    settings = load_settings(BrainSettings, argv, prog="cerebra-brain")
    log = setup_logging("brain", settings.log_level)
    try:
        policy = make_policy(settings)
        workers = worker_count(settings, policy)
    except ConfigError as err:
        print(f"cerebra-brain: {err}", file=sys.stderr)
        return 2
    try:
        sock = bind(settings.host, settings.port)
    except OSError as err:
        print(f"cerebra-brain: cannot listen on {settings.host}:{settings.port}: {err.strerror}", file=sys.stderr)
        return 2
    port = sock.getsockname()[1]
    log.info("listening on http://%s:%d (backend %s, %d worker process%s)", settings.host, port, policy.backend,
             workers, "" if workers == 1 else "es")
    print(f"cerebra-brain listening on http://{settings.host}:{port}", flush=True)
    exit_zero_on_sigterm()
    if workers == 1:
        return serve(settings, policy, sock)
    return supervise(settings, policy, sock, workers)


if __name__ == "__main__":
    raise SystemExit(main())
