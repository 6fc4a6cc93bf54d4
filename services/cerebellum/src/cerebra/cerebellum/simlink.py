"""The sim connection: the transport every robot shares (SimLink: the observation stream on its own thread,
reconnects with backoff, frames on demand), the mobile base's decoder and twists (MobileLink), and the
ordered command sender (TwistSender). Another robot's link subclasses SimLink (armlink.ArmLink)."""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, Self

import grpc

from cerebra.v1 import sim_pb2, sim_pb2_grpc

from .actions import Cmd
from .image import centre_grey_mean
from .metrics import Metrics
from .pose import Pose
from .scan import ScanView, scan_from_proto

log = logging.getLogger("cerebra.cerebellum.sim")

TWIST_TIMEOUT_S = 0.25       # a realtime SendTwist in flight longer than this is given up
DOWN_STOP_TIMEOUT_S = 0.05   # stream down: how long one try to stop the robot may take
FINAL_STOP_TIMEOUT_S = 2.0
FRAME_REQUEST_TIMEOUT_S = 2.0   # a lockstep RequestFrames (the sim answers at once)
TWIST_FAILING_AFTER = 3      # this many failed sends in a row: the status says the sim is not reached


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
    pose: Pose | None = None          # the odometry pose (None: not sent)
    _grey: float | None = None
    _grey_done: bool = False

    def grey_mean(self) -> float | None:
        """Centre-third grey mean, decoded once and only when asked (fallback path)."""
        if not self._grey_done:
            self._grey, self._grey_done = centre_grey_mean(self.jpeg), True
        return self._grey


class SimLink[R, C]:
    """The observation stream, decoded by a subclass into its robot's record `R`, and its command `C`'s calls.

    `on_demand`: subscribe for frames only after asking (`request_frames`, FRAMES_ON_REQUEST), not
    every frame; an observation without one carries the episode's latest frame forward (its
    stamp tells its age). A sim that predates frames on demand ignores the mode and sends them all.
    """

    def __init__(self, addr: str, on_obs: Callable[[R], None], on_state: Callable[[bool], None],
                 on_demand: bool = False):
        self.addr = addr
        self.on_demand = on_demand
        self.subscriber_id = f"cerebellum-{uuid.uuid4().hex[:12]}"
        self.frame_seq = -1          # seq of the latest observation that brought a frame
        self.frame_requests = 0      # RequestFrames calls made
        self._frames_unsupported = False
        self._last_frame: tuple[str, Any, float] | None = None   # (episode, frame(s), stamp)
        self._on_obs, self._on_state = on_obs, on_state
        self._channel = grpc.insecure_channel(addr)
        self._stub = sim_pb2_grpc.SimStub(self._channel)
        self._running = False
        self._call = None
        self._thread = threading.Thread(target=self._run, name="sim-stream", daemon=True)
        self.connected = False
        self.reconnects = 0

    def start(self) -> Self:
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
            except ValueError:   # the channel was closed under us (close())
                break
            if not self._running:
                break
            try:
                call = self._stub.StreamObservations(self.subscription())
                self._call = call
                self.reconnects += 1
                self._set_connected(True)
                log.info("observation stream open (%s)", self.addr)
                for obs in call:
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

    def subscription(self) -> sim_pb2.StreamObservationsRequest:
        if not self.on_demand:
            return sim_pb2.StreamObservationsRequest(subscriber_kind="cerebellum")
        return sim_pb2.StreamObservationsRequest(
            frames=sim_pb2.FrameSubscription(mode=sim_pb2.FRAMES_ON_REQUEST), subscriber_id=self.subscriber_id,
            subscriber_kind="cerebellum")

    def carry_frame[F](self, obs: sim_pb2.Observation, frame: F, stamp: float, has: bool) -> tuple[F, float]:
        """This observation's frame(s) (`has`), else the episode's latest, with its stamp."""
        if has:
            self._last_frame = (obs.episode_id, frame, stamp)
            self.frame_seq = obs.seq
            return frame, stamp
        last = self._last_frame
        if last is not None and last[0] == obs.episode_id:
            return last[1], last[2]
        return frame, stamp

    def request_frames(self, wait: bool) -> None:
        """Ask the sim for the frames of its next observation: `wait` for the answer (lockstep: before the
        step that renders them), else only start the call. Failures only cost that frame."""
        if not self.on_demand or self._frames_unsupported or not self.connected:
            return
        req = sim_pb2.RequestFramesRequest(subscriber_id=self.subscriber_id)
        self.frame_requests += 1
        if not wait:
            self._stub.RequestFrames.future(req, timeout=TWIST_TIMEOUT_S).add_done_callback(self._frames_done)
            return
        try:
            self._stub.RequestFrames(req, timeout=FRAME_REQUEST_TIMEOUT_S)
        except grpc.RpcError as err:
            self._frames_failed(err)

    def _frames_done(self, fut: grpc.Future) -> None:
        err = None if fut.cancelled() else fut.exception()
        if isinstance(err, grpc.RpcError):
            self._frames_failed(err)

    def _frames_failed(self, err: grpc.RpcError) -> None:
        code = err.code() if hasattr(err, "code") else None
        if code == grpc.StatusCode.UNIMPLEMENTED:
            # An older sim sends every frame anyway; something between that forwards the subscription but
            # not RequestFrames would send none: subscribe again for every frame.
            self._frames_unsupported, self.on_demand = True, False
            log.info("the sim does not take RequestFrames: subscribing for every frame")
            call = self._call
            if call is not None:
                call.cancel()
        else:
            log.debug("RequestFrames failed: %s", code)

    def _record(self, obs: sim_pb2.Observation, t: float) -> R:
        """The observation decoded for the robot's loop."""
        raise NotImplementedError

    def send_command(self, cmd: C, timeout_s: float) -> object:
        raise NotImplementedError

    def send_command_async(self, cmd: C, timeout_s: float) -> grpc.Future:
        """Start the command's call and return at once (the call's future resolves to the ack)."""
        raise NotImplementedError

    def close(self) -> None:
        self._running = False
        if self._call is not None:
            self._call.cancel()
        self._thread.join(3)
        self._channel.close()


class MobileLink(SimLink[ObsRecord, Cmd]):
    """SimLink decoding the mobile base's observations (scan sectors, frame, odometry) and sending twists."""

    def __init__(self, addr: str, on_obs: Callable[[ObsRecord], None], on_state: Callable[[bool], None],
                 front_deg: float = 15.0, side_deg: float = 20.0, on_demand: bool = False):
        super().__init__(addr, on_obs, on_state, on_demand)
        self._front, self._side = front_deg, side_deg

    def _record(self, obs: sim_pb2.Observation, t: float) -> ObsRecord:
        scan = scan_from_proto(obs.scan, self._front, self._side)
        jpeg, stamp = self.carry_frame(obs, obs.frame.jpeg, obs.frame.stamp, bool(obs.frame.jpeg))
        rec = ObsRecord(obs.seq, obs.episode_id, obs.sim_time, t, scan, jpeg, stamp)
        if obs.HasField("odom"):
            o = obs.odom
            rec.odom_v, rec.odom_omega, rec.pose = o.v, o.omega, Pose(o.x, o.y, o.yaw, o.stamp)
        return rec

    def send_twist(self, lin: float, ang: float, timeout_s: float) -> sim_pb2.TwistAck:
        return self._stub.SendTwist(sim_pb2.Twist(linear_x=lin, angular_z=ang), timeout=timeout_s)

    def send_twist_async(self, lin: float, ang: float, timeout_s: float) -> grpc.Future:
        """Start SendTwist and return at once (the call's future resolves to the ack)."""
        return self._stub.SendTwist.future(sim_pb2.Twist(linear_x=lin, angular_z=ang), timeout=timeout_s)

    def send_command(self, cmd: Cmd, timeout_s: float) -> object:
        return self.send_twist(cmd.lin, cmd.ang, timeout_s)

    def send_command_async(self, cmd: Cmd, timeout_s: float) -> grpc.Future:
        return self.send_twist_async(cmd.lin, cmd.ang, timeout_s)


class Command(Protocol):
    """What the sender needs of a command (a twist, an arm action vector)."""

    @property
    def is_zero(self) -> bool: ...
    @property
    def finite(self) -> bool: ...



class CommandLink[C: Command](Protocol):
    connected: bool

    def send_command(self, cmd: C, timeout_s: float) -> object: ...
    def send_command_async(self, cmd: C, timeout_s: float) -> grpc.Future: ...


class TwistSender[C: Command]:
    """Hands commands to the sim in order: at most one call in flight, the last one acknowledged is kept.

    `send(cmd, wait_s)` waits for the ack (the lockstep sim steps inside the call) or, with
    wait_s None, starts the call and handles its ack on arrival, so a realtime tick never waits
    on the sim's scheduling. `assume_stopped` starts from "the robot was last sent `zero`" (the
    stop twist; the arm's zero action, which holds the pose).
    """

    def __init__(self, link: CommandLink[C], metrics: Metrics, assume_stopped: bool, zero: C,
                 record_acks: bool = False) -> None:
        self.link = link
        self.metrics = metrics
        self.zero = zero
        self.last_sent: C | None = zero if assume_stopped else None
        self.acks_s: list[float] = []     # realtime ack round trips (with record_acks)
        self._record = record_acks
        self._future: grpc.Future | None = None
        self.failures_in_row = 0

    def _failed(self, err: object) -> None:
        self.metrics.twist_errors.inc()
        self.failures_in_row += 1
        if self.failures_in_row == TWIST_FAILING_AFTER:
            log.warning("SendTwist failed %d times in a row (%s): the status says sim_connected false until one "
                        "lands", TWIST_FAILING_AFTER, err)

    @property
    def failing(self) -> bool:
        """The last TWIST_FAILING_AFTER sends all failed: the robot is not getting its commands."""
        return self.failures_in_row >= TWIST_FAILING_AFTER

    def send(self, cmd: C, wait_s: float | None) -> bool:
        """True when the command went out (or, not waiting, was handed to gRPC)."""
        cmd = cmd if cmd.finite else self.zero
        if not self.link.connected:
            return self._stop_while_down(cmd)
        if wait_s is not None:
            return self.send_blocking(cmd, wait_s)
        self.await_ack(TWIST_TIMEOUT_S)
        fut = self.link.send_command_async(cmd, TWIST_TIMEOUT_S)
        started = time.monotonic()
        fut.add_done_callback(lambda f: self._on_ack(f, cmd, started))
        self._future = fut
        return True

    def _stop_while_down(self, cmd: C) -> bool:
        """Stream down: only try to stop the robot, briefly, so the tick never hangs on a dead sim."""
        if not cmd.is_zero or (self.last_sent is not None and self.last_sent.is_zero):
            return False
        return self.send_blocking(cmd, DOWN_STOP_TIMEOUT_S)

    def send_blocking(self, cmd: C, timeout_s: float) -> bool:
        self.await_ack(timeout_s)
        try:
            self.link.send_command(cmd, timeout_s)
        except grpc.RpcError as err:
            self._failed(err.code())
            return False
        self.last_sent = cmd
        self.failures_in_row = 0
        return True

    def send_final_stop(self) -> None:
        """The stop (zero) command at shutdown: after the call in flight, so it is the last the sim gets."""
        self.await_ack(TWIST_TIMEOUT_S)
        try:
            self.link.send_command(self.zero, FINAL_STOP_TIMEOUT_S)
            log.info("stop command sent (%s)", self.zero)
        except grpc.RpcError as err:
            log.warning("could not send the stop command: %s", err.code())

    def await_ack(self, timeout_s: float) -> None:
        """Let the twist still in flight (a slow sim) land first, so twists never overtake."""
        fut = self._future
        if fut is not None and not fut.done():
            try:
                fut.result(timeout=timeout_s)
            except (grpc.RpcError, grpc.FutureTimeoutError, grpc.FutureCancelledError):
                pass

    def _on_ack(self, fut: grpc.Future, sent: C, started: float) -> None:
        err = None if fut.cancelled() else fut.exception()
        if fut.cancelled() or err is not None:
            self._failed(err.code() if isinstance(err, grpc.RpcError) else "cancelled")
            return
        self.last_sent = sent
        self.failures_in_row = 0
        rtt = time.monotonic() - started
        self.metrics.twist_ack.observe(rtt)
        if self._record:
            self.acks_s.append(rtt)
