"""`cerebra record`'s observation.state: the scan summary with the sector widths it is given."""

from __future__ import annotations

import math

import pytest

from cerebra.cli.features import scan_minima
from cerebra.v1 import sim_pb2


def _scan_with_hit(deg: int, dist: float) -> sim_pb2.LaserScan:
    ranges = [math.inf] * 360
    ranges[deg] = dist
    return sim_pb2.LaserScan(angle_min=0.0, angle_increment=2 * math.pi / 360, range_min=0.12, range_max=3.5,
                             ranges=ranges)


def test_a_hit_25_degrees_off_is_in_front_only_with_a_wider_front_sector() -> None:
    scan = _scan_with_hit(25, 1.0)
    front, left, right, glob = scan_minima(scan)  # default: +-15 deg, like the cerebellum's default
    assert front == 3.5 and glob == 1.0
    front, *_ = scan_minima(scan, front_deg=30.0)
    assert front == 1.0


def test_side_sector_width_follows_the_setting() -> None:
    scan = _scan_with_hit(90 + 30, 0.8)  # 30 deg past straight left
    assert scan_minima(scan)[1] == 3.5
    assert scan_minima(scan, side_deg=35.0)[1] == pytest.approx(0.8)
