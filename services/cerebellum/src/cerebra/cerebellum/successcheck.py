"""The embodiment's own success check, for brains that never say done (LeRobot policies).

Opt-in (`--task-success-check sim`): a thread asks the sim's GetGroundTruth a few times a second
and keeps whether its episode's task is met: `task_success` (the arm's tasks) or `reached` (the
mobile base at rest within reach of the target). This is ground truth that only the sim has (a real
robot's bridge answers FAILED_PRECONDITION: no check), so a task ended by it says so: done_by
`embodiment`, reason "embodiment success check: ...". It never moves the robot; it only ends the task.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import grpc

from cerebra.v1 import sim_pb2, sim_pb2_grpc

log = logging.getLogger("cerebra.cerebellum.tasks")
POLL_S = 0.5


def verdict(gt: Any) -> str | None:
    """What a GroundTruth says about the episode's task: a label when it is met, else None."""
    if gt.task_success:
        return f"the sim's task_success ({gt.scenario})"
    if gt.reached:
        return f"the sim's reached ({gt.distance_to_target:.2f} m from the target, at rest)"
    return None


class SuccessCheck:
    """`ground_truth()` is the sim's GetGroundTruth (a callable so tests can stand in for it)."""

    def __init__(self, ground_truth: Callable[[], Any], period_s: float = POLL_S,
                 on_stop: Callable[[], None] | None = None) -> None:
        self._ground_truth = ground_truth
        self._on_stop = on_stop
        self.period_s = period_s
        self._latest: tuple[str, str | None] = ("", None)   # (episode id, verdict)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="success-check", daemon=True)
        self._warned = False

    def start(self) -> SuccessCheck:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2 * self.period_s + 5)
        if self._on_stop is not None:
            self._on_stop()

    def success(self, episode_id: str) -> str | None:
        """The check's verdict for `episode_id` (None: not met, or not known for that episode)."""
        ep, label = self._latest
        return label if ep == episode_id and episode_id else None

    def poll(self) -> None:
        """One look (the thread's loop body)."""
        try:
            gt = self._ground_truth()
        except grpc.RpcError as err:
            if not self._warned:
                log.warning("task success check: the sim's GetGroundTruth failed (%s): no embodiment check",
                            err.code().name if hasattr(err, "code") else err)
                self._warned = True
            return
        self._latest = (gt.episode_id, verdict(gt))

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.poll()


def sim_success_check(addr: str, timeout_s: float = 2.0) -> SuccessCheck:
    """The check on the sim at `addr` (a channel of its own, closed on stop)."""
    channel = grpc.insecure_channel(addr)
    stub = sim_pb2_grpc.SimStub(channel)
    return SuccessCheck(lambda: stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest(), timeout=timeout_s),
                        on_stop=channel.close)
