"""The sim connection: observation stream on its own thread (reconnect with backoff) and SendTwist."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import grpc

from cerebra.v1 import sim_pb2, sim_pb2_grpc

from .image import centre_grey_mean
from .scan import ScanView, scan_from_proto

log = logging.getLogger("cerebra.cerebellum.sim")


@dataclass
class ObsRecord:
    """One observation as the loop sees it."""

    seq: int
    episode_id: str
    sim_time: float
    recv_mono: float          # time.monotonic() when it arrived
    scan: ScanView
    jpeg: bytes
    frame_stamp: float
    odom_v: float | None = None       # body-frame velocities from the sim's odometry (None: not sent)
    odom_omega: float | None = None
    _grey: float | None = None
    _grey_done: bool = False

    def grey_mean(self) -> float | None:
        """Centre-third grey mean, decoded once and only when asked (fallback path)."""
        if not self._grey_done:
            self._grey, self._grey_done = centre_grey_mean(self.jpeg), True
        return self._grey


class SimLink:
    def __init__(self, addr: str, on_obs: Callable[[ObsRecord], None], on_state: Callable[[bool], None],
                 front_deg: float = 15.0, side_deg: float = 20.0):
        self.addr = addr
        self._on_obs, self._on_state = on_obs, on_state
        self._front, self._side = front_deg, side_deg
        self._channel = grpc.insecure_channel(addr)
        self._stub = sim_pb2_grpc.SimStub(self._channel)
        self._running = False
        self._call = None
        self._thread = threading.Thread(target=self._run, name="sim-stream", daemon=True)
        self.connected = False
        self.reconnects = 0

    def start(self) -> SimLink:
        self._running = True
        self._thread.start()
        return self

    def _set_connected(self, up: bool) -> None:
        if up != self.connected:
            self.connected = up
            self._on_state(up)

    def _run(self) -> None:
        backoff = 0.1
        while self._running:
            try:
                grpc.channel_ready_future(self._channel).result(timeout=backoff * 5)
            except grpc.FutureTimeoutError:
                backoff = min(backoff * 2, 2.0)
                continue
            if not self._running:
                break
            try:
                self._call = self._stub.StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=False))
                self.reconnects += 1
                self._set_connected(True)
                log.info("observation stream open (%s)", self.addr)
                for obs in self._call:
                    t = time.monotonic()
                    self._on_obs(self._record(obs, t))
                    backoff = 0.1
            except grpc.RpcError as err:
                if self._running:
                    code = err.code() if hasattr(err, "code") else None
                    log.warning("observation stream lost (%s); retrying in %.1fs", code, backoff)
            except Exception:
                log.exception("observation handling failed")
            self._set_connected(False)
            if self._running:
                time.sleep(backoff)
                backoff = min(backoff * 2, 2.0)

    def _record(self, obs: sim_pb2.Observation, t: float) -> ObsRecord:
        scan = scan_from_proto(obs.scan, self._front, self._side)
        odom = (obs.odom.v, obs.odom.omega) if obs.HasField("odom") else (None, None)
        return ObsRecord(obs.seq, obs.episode_id, obs.sim_time, t, scan, obs.frame.jpeg, obs.frame.stamp, *odom)

    def send_twist(self, lin: float, ang: float, timeout_s: float) -> sim_pb2.TwistAck:
        return self._stub.SendTwist(sim_pb2.Twist(linear_x=lin, angular_z=ang), timeout=timeout_s)

    def send_twist_async(self, lin: float, ang: float, timeout_s: float) -> grpc.Future:
        """Start SendTwist and return at once (the call's future resolves to the ack)."""
        return self._stub.SendTwist.future(sim_pb2.Twist(linear_x=lin, angular_z=ang), timeout=timeout_s)

    def close(self) -> None:
        self._running = False
        if self._call is not None:
            self._call.cancel()
        self._thread.join(3)
        self._channel.close()
