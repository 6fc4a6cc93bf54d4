"""One client of a running stack (sim, and cerebellum when given) for `cerebra eval` and `cerebra record`.

It owns the gRPC channels, the unary calls both need, and background pumps of the sim's
observation stream and the cerebellum's per-tick status stream. Each message is handed to the
consumer's callback under one condition, so a consumer can wait for "something new" without
polling. A stream that ends or fails while the client is open is a `StackError` on the next
`check()` / `wait()`: a dropped cerebellum or sim is reported at once, never waited out.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

import grpc

from cerebra.common.robot import MOBILE_BASE
from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2, sim_pb2_grpc

OnMessage = Callable[[Any], None]


class Deadlines:
    """Unary deadlines that follow the load: a call may take `factor` times the slowest of the recent
    calls, never less than its own base nor more than `factor` times it (on a loaded machine every call
    slows down together)."""

    def __init__(self, factor: float = 10.0, window: int = 50) -> None:
        self.factor = factor
        self._recent: deque[float] = deque(maxlen=window)

    def observe(self, seconds: float) -> None:
        self._recent.append(seconds)

    def timeout(self, base_s: float) -> float:
        return min(max(base_s, self.factor * max(self._recent, default=0.0)), self.factor * base_s)


class StackError(Exception):
    """The stack failed under us (a stream dropped, a call failed): a user-facing message, no traceback."""


class StreamPump:
    """Iterates a server stream in a daemon thread; each message goes to `on_message` with `cond` held."""

    def __init__(self, what: str, stream: Iterator[Any], on_message: OnMessage, cond: threading.Condition) -> None:
        self.what, self._stream, self._on_message, self._cond = what, stream, on_message, cond
        self.error: str | None = None
        self.closed = False
        self._thread = threading.Thread(target=self._pump, name=f"pump-{what}", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        reason = "the stream ended"
        try:
            for msg in self._stream:
                with self._cond:
                    self._on_message(msg)
                    self._cond.notify_all()
        except grpc.RpcError as err:
            reason = f"{err.code().name}: {err.details()}"
        with self._cond:
            if not self.closed:
                self.error = f"{self.what} stream lost ({reason})"
            self._cond.notify_all()

    def cancel(self) -> None:
        self.closed = True
        cancel = getattr(self._stream, "cancel", None)
        if cancel is not None:
            cancel()


class StackClient:
    """Channels, unary calls and stream pumps for one sim and (optionally) one cerebellum."""

    def __init__(self, sim_addr: str, cerebellum_addr: str = "") -> None:
        self.sim_addr, self.cerebellum_addr = sim_addr, cerebellum_addr
        self.sim_channel = grpc.insecure_channel(sim_addr)
        self.sim = sim_pb2_grpc.SimStub(self.sim_channel)
        self.cb_channel = grpc.insecure_channel(cerebellum_addr) if cerebellum_addr else None
        self.cb = cerebellum_pb2_grpc.CerebellumStub(self.cb_channel) if self.cb_channel else None
        self.cond = threading.Condition()
        self._pumps: list[StreamPump] = []
        self.latest_obs: Any = None  # the newest observation, once watch_observations runs
        self._spec: Any = None  # the sim's RobotSpec, once asked
        self.deadlines = Deadlines()

    # ------------------------------------------------------------------ streams

    def watch_observations(self, on_obs: OnMessage | None = None, omit_image: bool = False) -> None:
        def keep(obs: Any) -> None:
            self.latest_obs = obs
            if on_obs is not None:
                on_obs(obs)

        # Image-less: the evaluator (the sim renders nothing for it); with images: a recorder, every frame.
        req = sim_pb2.StreamObservationsRequest(omit_image=omit_image, subscriber_kind="eval" if omit_image else "recorder")
        stream = self.sim.StreamObservations(req)
        self._pumps.append(StreamPump("sim observation", stream, keep, self.cond))

    def watch_status(self, on_status: OnMessage) -> None:
        stream = self._cerebellum().WatchStatus(cerebellum_pb2.WatchStatusRequest(min_interval_s=0.0))
        self._pumps.append(StreamPump("cerebellum status", stream, on_status, self.cond))

    def check(self) -> None:
        """Raise StackError when a stream was lost."""
        for pump in self._pumps:
            if pump.error is not None:
                raise StackError(f"{pump.error} ({self._addr_of(pump.what)})")

    def wait(self, timeout_s: float) -> None:
        """Wait for the next message from any stream (or timeout_s); raise StackError when a stream was lost."""
        with self.cond:
            self.cond.wait(timeout_s)
        self.check()

    def wait_for(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until pred() (called with the condition held) is true; False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(min(left, 0.5))
                self._check_locked()
        return True

    def _check_locked(self) -> None:
        for pump in self._pumps:
            if pump.error is not None:
                raise StackError(f"{pump.error} ({self._addr_of(pump.what)})")

    def _addr_of(self, what: str) -> str:
        return self.cerebellum_addr if what.startswith("cerebellum") else self.sim_addr

    # ------------------------------------------------------------------ unary calls

    def _cerebellum(self) -> cerebellum_pb2_grpc.CerebellumStub:
        if self.cb is None:
            raise StackError("no cerebellum address given")
        return self.cb

    def _call(self, what: str, fn: Callable[[float], Any], base_s: float = 10.0, retry: bool = False) -> Any:
        """One unary call with a deadline that follows the load (`Deadlines`); a read (`retry`) that ran
        out of time is asked once more."""
        for attempt in (0, 1):
            t0 = time.monotonic()
            try:
                out = fn(self.deadlines.timeout(base_s))
                self.deadlines.observe(time.monotonic() - t0)
                return out
            except grpc.RpcError as err:
                code = err.code() if isinstance(err, grpc.Call) else None
                if code == grpc.StatusCode.DEADLINE_EXCEEDED:
                    self.deadlines.observe(time.monotonic() - t0)
                    if retry and attempt == 0:
                        continue
                addr = self.cerebellum_addr if what.startswith("cerebellum") else self.sim_addr
                raise StackError(f"{what} at {addr} failed: {err.code().name} {err.details()}") from None
        raise AssertionError("unreachable")

    def ground_truth(self) -> Any:
        return self._call("sim GetGroundTruth", lambda t: self.sim.GetGroundTruth(
            sim_pb2.GetGroundTruthRequest(), timeout=t), 10, retry=True)

    def reset(self, scenario: str, seed: int) -> Any:
        return self._call("sim Reset", lambda t: self.sim.Reset(
            sim_pb2.ResetRequest(scenario=scenario, seed=seed), timeout=t), 60)

    def send_twist(self, v: float, w: float) -> Any:
        return self._call("sim SendTwist", lambda t: self.sim.SendTwist(
            sim_pb2.Twist(linear_x=v, angular_z=w), timeout=t), 10)

    def send_action(self, values: list[float]) -> Any:
        return self._call("sim SendAction", lambda t: self.sim.SendAction(
            sim_pb2.ActionVector(values=values), timeout=t), 30)

    def robot_spec(self) -> Any:
        """The sim's RobotSpec (asked once: a sim serves one robot for its lifetime)."""
        if self._spec is None:
            self._spec = self._call("sim GetRobotSpec", lambda t: self.sim.GetRobotSpec(
                sim_pb2.GetRobotSpecRequest(), timeout=t), 10, retry=True)
        return self._spec

    def nudge(self) -> Any:
        """Make the sim publish another observation (lockstep: it advances one period) with a zero command:
        a zero twist on the mobile base, a zero SendAction of the spec's size on a vector robot (the arm, which
        refuses SendTwist)."""
        spec = self.robot_spec()
        if spec.kind == MOBILE_BASE.kind:
            return self.send_twist(0.0, 0.0)
        return self.send_action([0.0] * int(spec.action.dim))

    def status(self) -> Any:
        cb = self._cerebellum()
        return self._call("cerebellum GetStatus", lambda t: cb.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=t),
                          10, retry=True)

    def stop(self) -> None:
        cb = self._cerebellum()
        self._call("cerebellum Stop", lambda t: cb.Stop(cerebellum_pb2.StopRequest(), timeout=t), 10)

    def set_instruction(self, text: str, instruction_id: str = "") -> str:
        """Set the instruction; returns its id (the cerebellum's when none was given)."""
        cb = self._cerebellum()
        ack = self._call("cerebellum SetInstruction", lambda t: cb.SetInstruction(
            cerebellum_pb2.SetInstructionRequest(text=text, id=instruction_id), timeout=t), 10)
        return str(ack.id)

    def wait_obs(self, pred: Callable[[Any], bool], timeout_s: float) -> Any | None:
        """The newest observation once pred(observation) holds; None on timeout."""
        ok = self.wait_for(lambda: self.latest_obs is not None and pred(self.latest_obs), timeout_s)
        return self.latest_obs if ok else None

    # ------------------------------------------------------------------ driving a lockstep sim directly

    def reset_sim(self, scenario: str, seed: int) -> tuple[Any, Any]:
        """Reset and return (arena, first observation of the new episode)."""
        resp = self.reset(scenario, seed)
        ep = resp.episode_id
        obs = self.wait_obs(lambda o: o.episode_id == ep, 3.0)
        if obs is None:
            # the stream may have subscribed after Reset published: a zero command publishes another
            self.nudge()
            obs = self.wait_obs(lambda o: o.episode_id == ep, 10.0)
        if obs is None:
            raise StackError(f"no observation from the sim at {self.sim_addr} after Reset")
        return resp.arena, obs

    def step(self, v: float, w: float) -> tuple[Any, Any]:
        """Send a twist (lockstep: the sim advances one period); return (ack, the observation it published)."""
        ack = self.send_twist(v, w)
        obs = self.wait_obs(lambda o: o.seq >= ack.seq, 10.0)
        if obs is None:
            raise StackError(f"no observation from the sim at {self.sim_addr} after SendTwist")
        return ack, obs

    def ensure_reachable(self, timeout_s: float = 10.0) -> None:
        """Fail with a clear message when the sim (or the cerebellum) does not answer."""
        try:
            grpc.channel_ready_future(self.sim_channel).result(timeout=timeout_s)
        except grpc.FutureTimeoutError:
            raise StackError(f"cannot reach the sim at {self.sim_addr}") from None
        if self.cb is not None:
            try:
                self.cb.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=5)
            except grpc.RpcError as err:
                raise StackError(f"cannot reach the cerebellum at {self.cerebellum_addr}: "
                                 f"{err.code().name}") from None

    def close(self) -> None:
        for pump in self._pumps:
            pump.cancel()
        self.sim_channel.close()
        if self.cb_channel is not None:
            self.cb_channel.close()
