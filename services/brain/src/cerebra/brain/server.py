"""`cerebra-brain`: validate settings and the backend's configuration, bind, load, serve."""

from __future__ import annotations

import socket
import sys
import threading

import uvicorn

from cerebra.brain.app import BrainRuntime, create_app
from cerebra.brain.backends import make_policy
from cerebra.brain.policy import ConfigError
from cerebra.brain.settings import BrainSettings
from cerebra.common.logs import setup_logging
from cerebra.common.settings import load_settings


def bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def main(argv: list[str] | None = None) -> int:
    settings = load_settings(BrainSettings, argv, prog="cerebra-brain")
    log = setup_logging("brain", settings.log_level)
    try:
        policy = make_policy(settings)
    except ConfigError as err:
        print(f"cerebra-brain: {err}", file=sys.stderr)
        return 2
    rt = BrainRuntime(settings, policy)
    app = create_app(rt)
    try:
        sock = bind(settings.host, settings.port)
    except OSError as err:
        print(f"cerebra-brain: cannot listen on {settings.host}:{settings.port}: {err.strerror}", file=sys.stderr)
        return 2
    port = sock.getsockname()[1]
    config = uvicorn.Config(app, loop="uvloop", http="httptools", access_log=False, log_level="warning",
                            lifespan="off", timeout_keep_alive=30)
    server = uvicorn.Server(config)

    def load() -> None:
        rt.load()
        if rt.error:
            server.should_exit = True

    threading.Thread(target=load, name="brain-load", daemon=True).start()
    log.info("listening on http://%s:%d (backend %s)", settings.host, port, policy.backend)
    print(f"cerebra-brain listening on http://{settings.host}:{port}", flush=True)
    server.run(sockets=[sock])
    rt.executor.shutdown(wait=False, cancel_futures=True)
    if rt.error:
        print(f"cerebra-brain: backend {policy.backend} failed to load: {rt.error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
