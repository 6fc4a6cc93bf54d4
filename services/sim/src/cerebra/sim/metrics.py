"""Prometheus metrics of the sim (names start with cerebra_sim_)."""

from __future__ import annotations

from collections.abc import Iterable

from prometheus_client import Counter, Gauge, Histogram

from cerebra.common.metrics import LATENCY_BUCKETS_S

_FAST_BUCKETS = (0.00001, 0.00002, 0.00005, 0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01)

REAL_TIME_FACTOR = Gauge("cerebra_sim_real_time_factor", "Sim seconds per wall second over the last window")
SIM_TIME = Gauge("cerebra_sim_sim_time_seconds", "Sim time of the current episode")
STEP_SECONDS = Histogram("cerebra_sim_physics_step_seconds", "Wall time of one physics step (batch mean)",
                         buckets=_FAST_BUCKETS)
RENDER_SECONDS = Histogram("cerebra_sim_render_seconds", "Camera render + readback time",
                           buckets=LATENCY_BUCKETS_S)
LIDAR_SECONDS = Histogram("cerebra_sim_lidar_seconds", "One 360-ray lidar sweep", buckets=_FAST_BUCKETS)
ENCODE_SECONDS = Histogram("cerebra_sim_jpeg_encode_seconds", "JPEG encoding time", buckets=LATENCY_BUCKETS_S)
SUBSCRIBERS = Gauge("cerebra_sim_observation_subscribers", "Clients streaming observations")
OBSERVATIONS = Counter("cerebra_sim_observations_published_total", "Observations published")
FRAMES_DROPPED = Counter("cerebra_sim_frames_dropped_total",
                         "Realtime observations skipped because the render thread was still busy")
COLLISIONS = Counter("cerebra_sim_collisions_total", "Collision onsets of the robot, by what it hit", ["object"])
TWISTS = Counter("cerebra_sim_twists_total", "Twists received", ["result"])  # TWIST_RESULTS
WATCHDOG_STOPS = Counter("cerebra_sim_watchdog_stops_total", "Wheels stopped because no twist arrived in time")
RESETS = Counter("cerebra_sim_resets_total", "Episodes started", ["scenario"])
FRAMES_RENDERED = Counter("cerebra_sim_frames_rendered_total",
                          "Camera frames rendered (only those some subscriber needs at that step)", ["camera"])
FRAMES_SENT = Counter("cerebra_sim_frames_sent_total", "Camera frames sent, by camera and subscriber kind",
                      ["camera", "subscriber"])
FRAME_REQUESTS = Counter("cerebra_sim_frame_requests_total", "RequestFrames calls, by subscriber kind", ["subscriber"])

TWIST_RESULTS = ("ok", "clamped", "invalid")


def zero_labelled_counters(scenarios: Iterable[str]) -> None:
    """Export every known label set at 0 from start-up, so Prometheus's increase() sees the first event."""
    for result in TWIST_RESULTS:
        TWISTS.labels(result=result)
    for scenario in scenarios:
        RESETS.labels(scenario=scenario)


def zero_frame_counters(cameras: Iterable[str], kinds: Iterable[str]) -> None:
    """Every camera's render and send counters (each subscriber kind) at 0 from start-up."""
    kinds = tuple(kinds)
    for cam in cameras:
        FRAMES_RENDERED.labels(camera=cam)
        for kind in kinds:
            FRAMES_SENT.labels(camera=cam, subscriber=kind)
    for kind in kinds:
        FRAME_REQUESTS.labels(subscriber=kind)


def zero_collisions(objects: Iterable[str]) -> None:
    """Export a 0 for each object of the new arena before the robot can touch it (first collision included)."""
    for name in objects:
        COLLISIONS.labels(object=name)
