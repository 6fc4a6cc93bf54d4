"""The eval plot draws the brain's explored map (debug object, docs/CONTRACTS.md) at its world coordinates."""

from __future__ import annotations

import base64
import io
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
import pytest
from PIL import Image

from cerebra.cli import evalmetrics as em
from cerebra.cli.evalplot import MAP_RGBA, draw_map, explored_map, plot_episodes

OCCUPIED, FREE, UNKNOWN = 0, 255, 128


def _debug(cells: np.ndarray, origin: tuple[float, float], resolution: float) -> dict[str, Any]:
    """A brain debug object whose map PNG holds `cells` (row 0 = lowest y), as a brain would send it."""
    buf = io.BytesIO()
    Image.fromarray(cells.astype(np.uint8), mode="L").save(buf, format="PNG")
    h, w = cells.shape
    return {"map": {"origin_x": origin[0], "origin_y": origin[1], "resolution": resolution, "width": w, "height": h,
                    "png_b64": base64.b64encode(buf.getvalue()).decode()},
            "path": [[0.0, 0.0], [1.0, 0.5]], "target": [1.0, 0.5], "pose": [0.0, 0.0, 0.0], "mode": "explore"}


def _rendered(debug: dict[str, Any]) -> tuple[Any, np.ndarray]:
    """Draw `debug`'s map on an empty 4 x 4 m panel; return the axes and the figure's RGB pixels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 4), dpi=100)
    ax.set_facecolor((1.0, 0.0, 0.0))  # red where nothing of the map is drawn
    assert draw_map(ax, debug)
    ax.set_xlim(-2, 2)
    ax.set_ylim(-2, 2)
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()  # type: ignore[attr-defined]
    plt.close(fig)
    return ax, pixels


def _at(ax: Any, pixels: np.ndarray, x: float, y: float) -> tuple[int, int, int]:
    """The pixel colour at world (x, y): display coordinates count from the bottom, image rows from the top."""
    px, py = ax.transData.transform((x, y))
    r, g, b = pixels[pixels.shape[0] - 1 - int(round(py)), int(round(px))]
    return int(r), int(g), int(b)


def test_map_cells_land_at_their_world_coordinates_origin_lower_left() -> None:
    # 4 x 2 cells of 0.5 m from (-1, -0.5): row 0 spans y in [-0.5, 0], row 1 y in [0, 0.5].
    cells = np.full((2, 4), FREE)
    cells[0, 3] = OCCUPIED  # x in [0.5, 1.0], lowest row
    cells[1, 0] = UNKNOWN  # x in [-1, -0.5], upper row
    ax, pixels = _rendered(_debug(cells, (-1.0, -0.5), 0.5))
    occupied, free = MAP_RGBA["occupied"][:3], MAP_RGBA["free"][:3]
    assert _at(ax, pixels, 0.75, -0.25) == occupied  # in the lowest row (not flipped)
    assert _at(ax, pixels, 0.75, 0.25) == free  # the cell above it
    assert _at(ax, pixels, -0.75, -0.25) == free
    assert _at(ax, pixels, -0.75, 0.25) == (255, 0, 0)  # unknown: transparent, the panel shows through
    assert _at(ax, pixels, 1.25, 0.0) == (255, 0, 0)  # beyond the map's extent: nothing drawn
    assert _at(ax, pixels, 0.0, 0.75) == (255, 0, 0)


def test_a_debug_object_without_a_readable_map_draws_nothing() -> None:
    good = _debug(np.full((2, 2), FREE), (0.0, 0.0), 0.1)
    found = explored_map(good)
    assert found is not None and found.extent == pytest.approx((0.0, 0.2, 0.0, 0.2))
    assert explored_map(None) is None
    assert explored_map({"path": [], "mode": "explore"}) is None
    assert explored_map({"map": {**good["map"], "png_b64": "not base64!"}}) is None
    assert explored_map({"map": {**good["map"], "width": 3}}) is None  # size disagrees with the PNG
    assert explored_map({"map": {**good["map"], "resolution": 0}}) is None


def test_plot_with_a_map_differs_from_the_plot_without(tmp_path) -> None:
    from cerebra.testsupport.arena import make_arena

    arena = make_arena(2.0, 2.0, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0))
    trace = em.Trace("stage1", 7, "ep", 1.0, 0.0, 0.1, 0.55, 60.0, 1.35, start=(-1.0, 0.0, 0.0),
                     samples=[em.Sample(0.1 * i, -1.0 + 0.02 * i, 0.0, 0.0, 0.2, 0.0) for i in range(50)])
    result = em.score(trace)
    cells = np.full((20, 20), OCCUPIED)  # an all-black 2 x 2 m map under the trajectory
    plain, mapped = tmp_path / "plain.png", tmp_path / "mapped.png"
    plot_episodes([(arena, result)], str(plain))
    plot_episodes([(arena, result)], str(mapped), debugs=[_debug(cells, (-1.0, -1.0), 0.1)])
    dark = [int((np.asarray(Image.open(p).convert("L")) < 40).sum()) for p in (plain, mapped)]
    assert dark[1] > dark[0] + 1000, dark


class MappingBrain(BaseHTTPRequestHandler):
    """A brain over loopback speaking the brain's HTTP API (docs/CONTRACTS.md) that answers every `/act` with
    a slow forward action and a fixed debug object, as a mapping brain does."""

    debug: dict[str, Any] = {}

    def _answer(self, body: dict[str, Any]) -> None:
        payload = json.dumps(body).encode()
        self.send_response(200)
        self.send_header("content-type", "application/json")
        self.send_header("content-length", str(len(payload)))
        self.end_headers()
        self.wfile.write(payload)

    def do_GET(self) -> None:
        self._answer({"ok": True, "ready": True})

    def do_POST(self) -> None:
        self.rfile.read(int(self.headers.get("content-length") or 0))
        self._answer({"action": {"linear_x": 0.05, "angular_z": 0.0}, "model": "mapping-standin", "raw": "",
                      "latency_ms": 1.0, "debug": self.debug} if self.path == "/act" else {"ok": True})

    def log_message(self, *_args: object) -> None:
        return None


@pytest.mark.slow
def test_eval_keeps_the_brains_debug_object_of_each_episode_for_the_plot() -> None:
    from cerebra.cli.evalrun import Evaluator
    from cerebra.cli.procs import ProcessGroup, cerebellum_process, sim_process

    MappingBrain.debug = _debug(np.full((20, 20), FREE), (-1.0, -1.0), 0.1)
    server = ThreadingHTTPServer(("127.0.0.1", 0), MappingBrain)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with ProcessGroup() as group:
            sim, sim_addr, _ = sim_process(clock="lockstep")
            group.add(sim, wait_s=180)
            cb, cb_addr, _ = cerebellum_process(sim_addr=sim_addr, brain_url=f"http://127.0.0.1:{server.server_address[1]}",
                                                brain_hz=2.0, lockstep=True)
            group.add(cb, wait_s=120)
            ev = Evaluator(sim_addr, cb_addr, "lockstep", "explore the arena", time_limit_s=3.0)
            try:
                runs = [ev.run_episode("stage1", seed) for seed in (0, 1)]
            finally:
                ev.close()
    finally:
        server.shutdown()
        server.server_close()
    assert [r.brain_debug for r in runs] == [MappingBrain.debug] * 2
