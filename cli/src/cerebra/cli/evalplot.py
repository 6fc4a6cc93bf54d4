"""Top-down plots of evaluation episodes (matplotlib, Agg): arena, trajectory, start, target, outcome.

Layouts differ per seed (start, target, obstacles), so every episode gets its own small panel,
coloured by outcome, on one figure. When the brain left a debug object at the episode's end
(cerebellum GetBrainDebug, see docs/CONTRACTS.md), its explored map is drawn under the trajectory.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cerebra.cli.evalmetrics import EpisodeResult
from cerebra.common.robot import MOBILE_BASE

COLOURS = {"success": "#2e8b57", "collision": "#d62728", "timeout": "#ff8c00"}
# Map cells (0 occupied, 255 free, 128 unknown) as drawn: occupied dark, free a light blue (white would not
# show on the panel), unknown transparent. Values in between go to the nearest of the three.
MAP_RGBA = {"occupied": (38, 38, 38, 255), "free": (214, 228, 245, 255), "unknown": (0, 0, 0, 0)}


@dataclass(frozen=True)
class ExploredMap:
    """A brain's occupancy map: 8-bit cells, row 0 at the lowest y, in the odometry frame (= the sim's world)."""

    cells: Any  # numpy uint8 array, shape (height, width)
    origin_x: float
    origin_y: float
    resolution: float

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) in metres, as matplotlib's imshow takes it."""
        h, w = self.cells.shape
        return (self.origin_x, self.origin_x + w * self.resolution,
                self.origin_y, self.origin_y + h * self.resolution)


def explored_map(debug: Mapping[str, Any] | None) -> ExploredMap | None:
    """The map of a brain debug object, or None when it has none or it cannot be read."""
    m = (debug or {}).get("map")
    if not isinstance(m, Mapping):
        return None
    import numpy as np
    from PIL import Image

    try:
        img = Image.open(io.BytesIO(base64.b64decode(m["png_b64"], validate=True)))
        cells = np.asarray(img.convert("L"), dtype=np.uint8)
        res = float(m["resolution"])
        shape_ok = cells.shape == (int(m["height"]), int(m["width"]))
        found = ExploredMap(cells, float(m["origin_x"]), float(m["origin_y"]), res)
    except (KeyError, TypeError, ValueError, OSError):
        return None
    return found if shape_ok and res > 0 and math.isfinite(res) else None


def _hex(rgba: tuple[int, int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgba[:3])


def map_rgba(cells: Any) -> Any:
    """Map cells -> an RGBA image (uint8, same shape plus 4) in the MAP_RGBA colours."""
    import numpy as np

    out = np.empty((*cells.shape, 4), dtype=np.uint8)
    out[...] = MAP_RGBA["unknown"]
    out[cells < 64] = MAP_RGBA["occupied"]
    out[cells > 192] = MAP_RGBA["free"]
    return out


def draw_map(ax: Any, debug: Mapping[str, Any] | None) -> bool:
    """Draw the explored map of `debug` under everything else on `ax` (unknown cells left transparent)."""
    found = explored_map(debug)
    if found is None:
        return False
    ax.imshow(map_rgba(found.cells), origin="lower", extent=found.extent, interpolation="nearest", zorder=0)
    return True


def _draw_shape(ax: Any, shape: Any, **kw: Any) -> None:
    from matplotlib.patches import Circle, Polygon

    if shape.kind == 2:  # CYLINDER
        ax.add_patch(Circle((shape.x, shape.y), shape.radius, **kw))
        return
    c, s = math.cos(shape.yaw), math.sin(shape.yaw)
    corners = [(sx * shape.half_x, sy * shape.half_y) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    ax.add_patch(Polygon([(shape.x + c * x - s * y, shape.y + s * x + c * y) for x, y in corners], closed=True, **kw))


def plot_episodes(episodes: Sequence[tuple[Any, EpisodeResult]], path: str, title: str = "",
                  debugs: Sequence[Mapping[str, Any] | None] = ()) -> None:
    """One panel per episode; `episodes` holds (sim_pb2.Arena, EpisodeResult) pairs, `debugs` the brain's
    debug object at each episode's end (or None), in the same order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch

    n = max(len(episodes), 1)
    cols = min(n, max(1, math.ceil(math.sqrt(n * 1.6))))
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 2.2 * rows + 0.7), squeeze=False)
    for ax in axes.flat:
        ax.set_axis_off()
    maps = list(debugs) + [None] * (len(episodes) - len(debugs))
    any_map = False
    for ax, (arena, r), debug in zip(axes.flat, episodes, maps, strict=False):
        any_map = draw_map(ax, debug) or any_map
        colour = COLOURS.get(r.outcome, "grey")
        ax.set_axis_on()
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        for spine in ax.spines.values():
            spine.set_visible(False)
        hx, hy = arena.half_x, arena.half_y
        ax.set_xlim(-hx - 0.15, hx + 0.15)
        ax.set_ylim(-hy - 0.15, hy + 0.15)
        for w in arena.walls:
            _draw_shape(ax, w, color="#555555", lw=0)
        for o in arena.obstacles:
            _draw_shape(ax, o, color="#9a9a9a" if not o.moving else "#c9a0dc", lw=0, alpha=0.9)
            if o.moving:
                ax.plot([o.x], [o.y], marker="x", color="#7b4f9d", ms=3)
        t = arena.target
        ax.add_patch(Circle((t.x, t.y), t.radius + MOBILE_BASE.reach_m, fill=False, ls="--", lw=0.6, color="#4a90d9"))
        ax.add_patch(Circle((t.x, t.y), t.radius, color="white", ec="black", lw=0.8, zorder=3))
        if r.trajectory:
            xs, ys = zip(*r.trajectory, strict=True)
            ax.plot(xs, ys, color=colour, lw=1.4, zorder=4)
            ax.plot([xs[-1]], [ys[-1]], marker="o", color=colour, ms=3.5, zorder=5)
        sx, sy, syaw = r.start
        ax.plot([sx], [sy], marker="s", color="black", ms=3.5, zorder=5)
        ax.arrow(sx, sy, 0.3 * math.cos(syaw), 0.3 * math.sin(syaw), width=0.02, head_width=0.1, color="black",
                 length_includes_head=True, zorder=5)
        ax.set_title(f"seed {r.seed}: {r.outcome}" + (f" spl {r.spl:.2f}" if r.success else ""), fontsize=7,
                     color=colour)
    handles: list[Any] = [Line2D([], [], color=c, lw=2, label=k) for k, c in COLOURS.items()]
    handles += [Line2D([], [], marker="s", color="black", ls="", label="start"),
                Line2D([], [], marker="o", color="white", mec="black", ls="", label="target"),
                Line2D([], [], color="#4a90d9", ls="--", label="reach")]
    if any_map:
        handles += [Patch(color=_hex(MAP_RGBA["free"]), label="explored (brain map)"),
                    Patch(color=_hex(MAP_RGBA["occupied"]), label="mapped obstacle")]
    ncol = min(len(handles), max(2, int(fig.get_figwidth() / 1.1)))  # about 1.1 in an entry: more rows if narrow
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    legend_h = 0.25 * math.ceil(len(handles) / ncol) / fig.get_figheight()  # about 0.25 in a legend row
    fig.tight_layout(rect=(0, legend_h, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)
