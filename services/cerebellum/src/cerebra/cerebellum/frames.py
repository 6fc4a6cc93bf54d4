"""Frames on demand (docs/CONTRACTS.md, "Frames on demand"): when the loop asks the sim for a frame.

The sim renders a camera only for a subscriber that needs it; the cerebellum needs one only for a
brain request. So each tick asks whether a request may fall due by the next observation (the lead
time), and if so asks the sim once for the frames of its next observation. State and scan come
at every step regardless.
"""

from __future__ import annotations

from dataclasses import dataclass

RETRY_OBS = 5   # ask again when the frame asked for has not come this many observations later
FRAME_WAIT_TICKS = 4   # a due request waits this many ticks for its frame before it backs off


def lead_s(lockstep: bool, tick_s: float, max_image_age_s: float) -> float:
    """How far ahead of a brain request its frame is asked for. Lockstep: one step (the next
    observation is the request's). Realtime: two ticks (the sim renders at its next step, the frame
    travels, the tick after uses it), never more than half the frame age a request may send."""
    if lockstep:
        return tick_s
    return min(2.0 * tick_s, 0.5 * max_image_age_s)


def frame_wait(on_demand: bool, tick_s: float) -> float:
    """How long a due brain request waits for the frame asked for (0: frames are not on demand)."""
    return FRAME_WAIT_TICKS * tick_s if on_demand else 0.0


@dataclass
class FrameDemand:
    """Asks once per brain request (again only when the frame asked for did not come, or came and
    could not be used). A request is told apart from the next by the answers: once one has been
    answered since the ask, its frame is used up, so a request still (or again) due needs a new one.
    With a brain due every tick (brain_hz = the control rate) `due` never goes false between two
    requests, and without that each request would be sent an ever older frame. `asked_seq`: the seq
    of the latest observation when it last asked; `asked_answered`: the answers counted then."""

    retry_obs: int = RETRY_OBS
    asked_seq: int | None = None
    asked_answered: int = 0

    def should_ask(self, seq: int, due: bool, waiting: bool, frame_seq: int, answered: int = 0) -> bool:
        """`seq`: the latest observation's; `due`: a brain request may fall due by the next observation;
        `waiting`: one is due now and found no usable frame; `frame_seq`: the seq of the observation
        that brought the latest frame; `answered`: the brain requests answered so far (any outcome)."""
        if not due and not waiting:
            self.asked_seq = None
            return False
        if self.asked_seq is not None and answered == self.asked_answered:
            came = frame_seq > self.asked_seq
            if came and not waiting:
                return False
            if not came and seq - self.asked_seq < self.retry_obs:
                return False
        self.asked_seq, self.asked_answered = seq, answered
        return True
