"""What wakes the control loop: the newest observation, instruction changes, the running flag."""

from __future__ import annotations

import threading
import time
import uuid
from dataclasses import dataclass
from typing import Protocol

_EMA_KEEP = 0.9   # weight of the old sensor-period estimate


class Timed(Protocol):
    """What the loop needs of any observation record (the mobile base's ObsRecord, the arm's ArmRecord)."""

    @property
    def seq(self) -> int: ...
    @property
    def episode_id(self) -> str: ...
    @property
    def sim_time(self) -> float: ...
    @property
    def recv_mono(self) -> float: ...      # time.monotonic() when it arrived



@dataclass(frozen=True)
class Instruction:
    text: str = ""
    id: str = ""
    set_at: float = 0.0
    gen: int = 0      # bumped on every set/clear, so a waiting lockstep loop notices

    def replaced_by(self, text: str, ident: str = "") -> Instruction:
        """The next instruction (empty text: cleared)."""
        if not text:
            return Instruction(gen=self.gen + 1)
        return Instruction(text, ident or uuid.uuid4().hex[:12], time.time(), self.gen + 1)


class LoopInputs[R: Timed]:
    """The loop's wake-up condition and the state it waits on."""

    def __init__(self) -> None:
        self.wake = threading.Condition()
        self.latest: R | None = None
        self.obs_period_ema: float | None = None   # the sensor's period, for the realtime phase lock
        self.running = False
        self.last_ticked_seq = -1

    def on_obs(self, rec: R) -> None:
        prev = self.latest
        if prev is not None and prev.seq != rec.seq and 0 < rec.recv_mono - prev.recv_mono < 1.0:
            gap = rec.recv_mono - prev.recv_mono
            ema = self.obs_period_ema
            self.obs_period_ema = gap if ema is None else _EMA_KEEP * ema + (1 - _EMA_KEEP) * gap
        with self.wake:
            self.latest = rec
            self.wake.notify_all()

    def notify(self) -> None:
        with self.wake:
            self.wake.notify_all()

    def stop(self) -> None:
        self.running = False
        self.notify()

    def is_fresh(self, rec: R | None) -> bool:
        """An observation not ticked on yet."""
        return rec is not None and rec.seq != self.last_ticked_seq
