"""Scenarios stage1-stage4 (docs/CONTRACTS.md): seeded random layouts that are always solvable.

A layout is plain data (walls, obstacles, target, start). It is checked on an
occupancy grid inflated by the robot's circumscribed radius: a layout without a
free path from the start to the reach region around the target is resampled.
`layout_xml` turns a layout into the MJCF of the arena (arena.xml + robot.xml).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from importlib import resources
from string import Template

import numpy as np

from cerebra.common.geometry import surface_distance
from cerebra.common.robot import MOBILE_BASE

SCENARIOS = ("stage1", "stage2", "stage3", "stage4")
TARGET_RADIUS = 0.10
TARGET_HEIGHT = 0.5
WALL_HEIGHT = 0.5
WALL_HALF_T = 0.05  # outer/inner wall half thickness
OBSTACLE_HEIGHT = 0.4
CONTROL_PERIOD_S = 0.1
MIN_START_TARGET = 1.2
CLEAR_START = 0.6  # obstacle surface to start centre
CLEAR_TARGET = 0.7  # obstacle surface to target centre
GRID_RES = 0.05
TIME_LIMITS = {"stage1": 60.0, "stage2": 60.0, "stage3": 90.0, "stage4": 90.0}
_SALT = {"stage1": 1, "stage2": 2, "stage3": 3, "stage4": 4}


@dataclass
class Shape:
    """A box (half_x, half_y) or cylinder (radius) standing on the floor."""

    name: str
    kind: str  # "box" | "cylinder"
    x: float
    y: float
    yaw: float = 0.0
    half_x: float = 0.0
    half_y: float = 0.0
    radius: float = 0.0
    # Moving obstacles (stage3): centre + amp * sin(2 pi t / period + phase) * (cos dir, sin dir).
    moving: bool = False
    amp: float = 0.0
    direction: float = 0.0
    period: float = 1.0
    phase: float = 0.0

    def pos_at(self, t: float) -> tuple[float, float]:
        if not self.moving:
            return self.x, self.y
        s = self.amp * math.sin(2.0 * math.pi * t / self.period + self.phase)
        return self.x + s * math.cos(self.direction), self.y + s * math.sin(self.direction)

    def vel_at(self, t: float) -> tuple[float, float]:
        """World-frame velocity (m/s) at sim time t: the time derivative of pos_at; 0 for a fixed shape."""
        if not self.moving:
            return 0.0, 0.0
        w = 2.0 * math.pi / self.period
        ds = self.amp * w * math.cos(w * t + self.phase)
        return ds * math.cos(self.direction), ds * math.sin(self.direction)

    def distance(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Distance from points to the surface (0 inside); a moving shape counts its whole sweep."""
        if self.moving:
            ts = np.linspace(0.0, self.period, 24, endpoint=False)
            return np.min([_static_distance(self, *self.pos_at(float(t)), xs, ys) for t in ts], axis=0)
        return _static_distance(self, self.x, self.y, xs, ys)


def _static_distance(s: Shape, cx: float, cy: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    return surface_distance(xs, ys, cx, cy, cylinder=s.kind == "cylinder", radius=s.radius, yaw=s.yaw,
                            half_x=s.half_x, half_y=s.half_y)


@dataclass
class Layout:
    scenario: str
    seed: int
    half_x: float
    half_y: float
    start: tuple[float, float, float]  # x, y, yaw
    target: Shape
    walls: list[Shape] = field(default_factory=list)  # outer then inner
    obstacles: list[Shape] = field(default_factory=list)

    @property
    def time_limit_s(self) -> float:
        return TIME_LIMITS[self.scenario]


def _outer_walls(hx: float, hy: float) -> list[Shape]:
    t = WALL_HALF_T
    return [
        Shape("wall_north", "box", 0.0, hy + t, half_x=hx + 2 * t, half_y=t),
        Shape("wall_south", "box", 0.0, -hy - t, half_x=hx + 2 * t, half_y=t),
        Shape("wall_east", "box", hx + t, 0.0, half_x=t, half_y=hy),
        Shape("wall_west", "box", -hx - t, 0.0, half_x=t, half_y=hy),
    ]


def _uniform_point(rng: np.random.Generator, hx: float, hy: float, margin: float) -> tuple[float, float]:
    return float(rng.uniform(-hx + margin, hx - margin)), float(rng.uniform(-hy + margin, hy - margin))


def _random_obstacle(rng: np.random.Generator, name: str, hx: float, hy: float) -> Shape:
    x, y = _uniform_point(rng, hx, hy, 0.3)
    if rng.random() < 0.5:
        return Shape(name, "cylinder", x, y, radius=float(rng.uniform(0.1, 0.2)))
    return Shape(name, "box", x, y, yaw=float(rng.uniform(-math.pi, math.pi)),
                 half_x=float(rng.uniform(0.1, 0.22)), half_y=float(rng.uniform(0.1, 0.22)))


def _moving_obstacle(rng: np.random.Generator, name: str, hx: float, hy: float) -> Shape:
    amp = float(rng.uniform(0.3, 0.6))
    speed = float(rng.uniform(0.1, 0.18))  # peak speed, m/s (robot max 0.26)
    radius = float(rng.uniform(0.12, 0.16))
    m = amp + radius + 0.1
    x, y = _uniform_point(rng, hx, hy, min(m, hx - 0.1))
    return Shape(name, "cylinder", x, y, radius=radius, moving=True, amp=amp,
                 direction=float(rng.uniform(0, math.pi)), period=2 * math.pi * amp / speed,
                 phase=float(rng.uniform(0, 2 * math.pi)))


def _inner_walls(rng: np.random.Generator, hx: float, hy: float) -> tuple[list[Shape], float, bool]:
    """Two parallel walls with openings at opposite ends (an S-shaped corridor), randomly rotated.

    Returns the walls, their offset `a` from the centre line and whether they run along y.
    """
    a = float(rng.uniform(0.7, 0.9))
    gap = float(rng.uniform(1.0, 1.2))
    flip = 1.0 if rng.random() < 0.5 else -1.0
    along_y = rng.random() < 0.5  # walls parallel to y (split along x) or to x
    span = hy if along_y else hx
    length = 2 * span - gap
    walls = []
    for i, (offset, side) in enumerate(((-a, -1.0), (a, 1.0))):
        c = side * flip * (span - length / 2)  # wall attached to one outer wall
        if along_y:
            walls.append(Shape(f"wall_inner_{i}", "box", offset, c, half_x=WALL_HALF_T, half_y=length / 2))
        else:
            walls.append(Shape(f"wall_inner_{i}", "box", c, offset, half_x=length / 2, half_y=WALL_HALF_T))
    return walls, a, along_y


def _region(u: float, a: float) -> int:
    """Which of the three corridors of the S (0, 1, 2) the coordinate across the walls falls in."""
    return 0 if u < -a else (2 if u > a else 1)


def generate(scenario: str, seed: int) -> Layout:
    """The layout for (scenario, seed); deterministic, solvable, resampled until it is."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; expected one of {', '.join(SCENARIOS)}")
    rng = np.random.default_rng([_SALT[scenario], int(seed)])
    hx = hy = 2.25 if scenario == "stage4" else 2.0
    for _ in range(500):
        layout = _sample(rng, scenario, int(seed), hx, hy)
        if layout is not None and solvable(layout):
            return layout
    raise RuntimeError(f"no solvable layout for {scenario} seed {seed}")  # never seen in practice


def _sample(rng: np.random.Generator, scenario: str, seed: int, hx: float, hy: float) -> Layout | None:
    walls = _outer_walls(hx, hy)
    sx, sy = _uniform_point(rng, hx, hy, 0.5)
    tx, ty = _uniform_point(rng, hx, hy, 0.6)
    if math.hypot(tx - sx, ty - sy) < MIN_START_TARGET:
        return None
    if scenario == "stage4":
        inner, a, along_y = _inner_walls(rng, hx, hy)
        walls += inner
        rs, rt = (_region(sx, a), _region(tx, a)) if along_y else (_region(sy, a), _region(ty, a))
        if rs == 1 or rt == rs:  # start at one end of the S, target in another corridor: a real maze run
            return None
    target = Shape("target", "cylinder", tx, ty, radius=TARGET_RADIUS)
    start = (sx, sy, float(rng.uniform(-math.pi, math.pi)))
    obstacles: list[Shape] = []
    if scenario == "stage2":
        obstacles = [_random_obstacle(rng, f"obstacle_{i}", hx, hy) for i in range(int(rng.integers(3, 6)))]
    elif scenario == "stage3":
        n_moving = int(rng.integers(2, 4))
        obstacles = [_moving_obstacle(rng, f"obstacle_{i}", hx, hy) for i in range(n_moving)]
        obstacles += [_random_obstacle(rng, f"obstacle_{n_moving + i}", hx, hy)
                      for i in range(int(rng.integers(0, 2)))]
    elif scenario == "stage4":
        obstacles = [_random_obstacle(rng, f"obstacle_{i}", hx, hy) for i in range(int(rng.integers(0, 2)))]
    pts_x, pts_y = np.array([sx, tx]), np.array([sy, ty])
    for o in obstacles:
        d = o.distance(pts_x, pts_y)
        if d[0] < CLEAR_START or d[1] < CLEAR_TARGET:
            return None
    for w in walls[4:]:
        d = w.distance(pts_x, pts_y)
        if d[0] < 0.5 or d[1] < 0.6:
            return None
    return Layout(scenario, seed, hx, hy, start, target, walls, obstacles)


def occupancy(layout: Layout, inflate: float = MOBILE_BASE.robot_radius,
              res: float = GRID_RES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(blocked, xs, ys): cells whose centre is within `inflate` of anything solid (moving sweeps included)."""
    nx, ny = round(2 * layout.half_x / res), round(2 * layout.half_y / res)
    xs = -layout.half_x + (np.arange(nx) + 0.5) * res
    ys = -layout.half_y + (np.arange(ny) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    dist = np.minimum(layout.half_x - np.abs(gx), layout.half_y - np.abs(gy))
    for s in [*layout.walls, *layout.obstacles, layout.target]:
        dist = np.minimum(dist, s.distance(gx, gy))
    return dist < inflate, gx, gy


def solvable(layout: Layout) -> bool:
    """A free 8-connected path exists from the start cell to a cell within reach of the target."""
    blocked, gx, gy = occupancy(layout, MOBILE_BASE.robot_radius + 0.02)
    goal = (layout.target.distance(gx, gy) <= MOBILE_BASE.reach_m - 0.05) & ~blocked
    res = gx[1, 0] - gx[0, 0]
    i0 = int((layout.start[0] + layout.half_x) / res)
    j0 = int((layout.start[1] + layout.half_y) / res)
    if blocked[i0, j0] or not goal.any():
        return False
    seen = np.zeros_like(blocked)
    seen[i0, j0] = True
    queue = deque([(i0, j0)])
    nx, ny = blocked.shape
    while queue:
        i, j = queue.popleft()
        if goal[i, j]:
            return True
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if 0 <= a < nx and 0 <= b < ny and not seen[a, b] and not blocked[a, b]:
                    seen[a, b] = True
                    queue.append((a, b))
    return False


def _geom_xml(s: Shape, material: str, height: float) -> str:
    z = height / 2
    common = f'name="{s.name}" material="{material}" contype="2" conaffinity="2" group="0"'
    if s.kind == "box":
        return (f'<geom {common} type="box" pos="{s.x:.6f} {s.y:.6f} {z}" euler="0 0 {s.yaw:.6f}" '
                f'size="{s.half_x:.6f} {s.half_y:.6f} {z}"/>')
    return f'<geom {common} type="cylinder" pos="{s.x:.6f} {s.y:.6f} {z}" size="{s.radius:.6f} {z}"/>'


def layout_xml(layout: Layout, width: int = 320, height: int = 240) -> str:
    """MJCF text of the arena; moving obstacles are mocap bodies driven from sim time."""
    parts = []
    for w in layout.walls:
        parts.append(_geom_xml(w, "wall" if w.name in ("wall_north", "wall_south", "wall_east", "wall_west")
                               else "inner_wall", WALL_HEIGHT))
    for o in layout.obstacles:
        if o.moving:
            x, y = o.pos_at(0.0)
            moved = Shape(o.name, o.kind, 0.0, 0.0, radius=o.radius)
            parts.append(f'<body name="{o.name}" mocap="true" pos="{x:.6f} {y:.6f} 0">'
                         f'{_geom_xml(moved, "moving_obstacle", OBSTACLE_HEIGHT)}</body>')
        else:
            parts.append(_geom_xml(o, "obstacle", OBSTACLE_HEIGHT))
    parts.append(_geom_xml(layout.target, "target", TARGET_HEIGHT))
    template = Template(resources.files("cerebra.sim").joinpath("assets/arena.xml").read_text())
    return template.substitute(offwidth=width, offheight=height,
                               world="\n".join("    " + p for p in parts))


def robot_xml() -> bytes:
    return resources.files("cerebra.sim").joinpath("assets/robot.xml").read_bytes()
