"""Prometheus metrics of cerebra-robot-bridge (names start with cerebra_robot_bridge_). It also exports the
sim's observation metrics (cerebra_sim_observations_published_total, ..._jpeg_encode_seconds,
..._frames_dropped_total, ..._resets_total, ..._observation_subscribers), since it stands in for the sim."""

from __future__ import annotations

from prometheus_client import Counter, Histogram

from cerebra.common.metrics import LATENCY_BUCKETS_S

ACTION_RESULTS = ("ok", "clipped", "invalid", "dropped")  # dropped: superseded or its caller gave up
ACTIONS = Counter("cerebra_robot_bridge_actions_total", "SendAction calls by result", ["result"])
ACTION_SECONDS = Histogram("cerebra_robot_bridge_send_action_seconds", "Wall time of robot.send_action",
                           buckets=LATENCY_BUCKETS_S)
READ_SECONDS = Histogram("cerebra_robot_bridge_get_observation_seconds", "Wall time of robot.get_observation",
                         buckets=LATENCY_BUCKETS_S)
READ_ERRORS = Counter("cerebra_robot_bridge_read_errors_total", "robot.get_observation calls that raised")

for _result in ACTION_RESULTS:
    ACTIONS.labels(result=_result)
