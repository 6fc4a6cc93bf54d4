"""Figures for the upstream liveness goals (a benchmark, not a test): run
`.venv/bin/python services/brain/tests/standins/liveness_figures.py` from the repo root.

Goals: upstream stopped -> /act 503 within 100 ms and /health not ready within 5 s;
upstream back -> ready within 5 s; a hung upstream -> not ready within 5 s.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from brain_testutil import Brain, stop_brain

from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from standins.brainproc import start_listening
from standins.openai import OpenAIStandIn


def _seconds_until(brain: Brain, ready: bool) -> float:
    t0 = time.monotonic()
    wait_until(lambda: brain.client.get("/health").json()["ready"] is ready, 30, f"ready={ready}", 0.02)
    return time.monotonic() - t0


def _act_ms(brain: Brain, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        status = brain.act().status_code
        out.append((time.perf_counter() - t0) * 1000)
        assert status == 503, status
    return out


def main() -> None:
    port = free_port()
    srv = OpenAIStandIn("openai", port=port)
    brain = start_listening("--backend", "cloud", "--cloud-base-url", f"http://127.0.0.1:{port}/v1",
                            "--cloud-model", "tiny-vlm")
    try:
        _seconds_until(brain, True)
        brain.act()
        srv.stop()
        first = _act_ms(brain, 1)[0]
        not_ready = _seconds_until(brain, False)
        known = _act_ms(brain, 20)
        srv.start()
        back = _seconds_until(brain, True)
        srv.hung = True
        hung = _seconds_until(brain, False)
        srv.hung = False
        print(f"stopped: first /act 503 in {first:.1f} ms; health not ready after {not_ready:.2f} s; "
              f"/act 503 p50 {statistics.median(known):.1f} ms, max {max(known):.1f} ms (prober knows)")
        print(f"back: ready after {back:.2f} s; hung: not ready after {hung:.2f} s")
    finally:
        srv.hung = False
        stop_brain(brain)
        srv.close()


if __name__ == "__main__":
    main()
