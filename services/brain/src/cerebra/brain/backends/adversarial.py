"""Adversarial brain for evaluation: proves the cerebellum's safety layer holds whatever the brain says.

charge: full speed toward the nearest obstacle in the lidar summary (turn toward the
side whose minimum is smaller; full speed ahead when the front is the nearest, or when
no usable summary came). random: seeded uniform twists over the whole brain range.
Needs no image understanding (the image is still validated by /act).

The arm (ADVERSARIAL_ROBOT=arm, or auto: an arm-shaped request) plays one of the attack patterns of
arm_attacks.py (charge, random, dive, rotate, oscillate, saturate, slam); the step count survives
requests, /reset starts over. Answers are chunks of BRAIN_RULE_CHUNK actions, 0.05 s apart, and say
which pattern and phase ran. On the mobile base the arm-only patterns act as charge.
"""

from __future__ import annotations

import random
import threading
from typing import Any

from cerebra.brain.backends.arm_attacks import attack
from cerebra.brain.policy import Action, ActionVector, Inference, Observation, finite
from cerebra.brain.settings import BrainSettings
from cerebra.common.arm import ARM


class AdversarialPolicy:
    backend = "adversarial"
    decode_width = 1   # smallest decode: only checks that the image is an image
    looks_at_images = False   # arm answers say images_used: false (the cerebellum stops asking for frames)
    concurrent = True
    stateless = False
    device = "cpu"

    def __init__(self, settings: BrainSettings) -> None:
        self.mode = settings.adversarial_mode
        self.seed = settings.adversarial_seed
        self.model = f"adversarial:{self.mode}"
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.robot = settings.adversarial_robot
        self.robots = ("mobile_base", ARM.kind) if self.robot == "auto" else (self.robot,)
        self.chunk = settings.rule_chunk
        self._lock = threading.Lock()
        self._rng = random.Random(self.seed)
        self._arm_step = 0

    def load(self) -> None:
        pass

    def reset(self) -> None:
        with self._lock:
            self._rng = random.Random(self.seed)
            self._arm_step = 0

    def health(self) -> dict[str, Any]:
        return {"mode": self.mode, "seed": self.seed, "robot": self.robot}

    def infer(self, obs: Observation) -> Inference:
        if obs.images_bgr:
            return self._arm()
        if self.mode == "random":
            with self._lock:
                lin = self._rng.uniform(-self.max_lin, self.max_lin)
                ang = self._rng.uniform(-self.max_ang, self.max_ang)
            return Inference([Action(lin, ang)], raw="random")
        return self._charge(obs.scan)

    def _charge(self, scan: dict[str, Any] | None) -> Inference:
        if not scan or scan.get("ok") is False:
            return Inference([Action(self.max_lin, 0.0)], raw="charge: no scan, full ahead")
        mins = {k: finite(scan.get(f"{k}_min_m")) for k in ("front", "left", "right")}
        known = {k: v for k, v in mins.items() if v is not None}
        if not known:
            return Inference([Action(self.max_lin, 0.0)], raw="charge: nothing in range, full ahead")
        nearest = min(known, key=lambda k: known[k])
        if nearest == "front":
            return Inference([Action(self.max_lin, 0.0)], raw=f"charge: front {known['front']:.2f}m nearest")
        turn = self.max_ang if nearest == "left" else -self.max_ang
        return Inference([Action(0.0, turn)], raw=f"charge: turn {nearest} ({known[nearest]:.2f}m)")

    def _arm(self) -> Inference:
        with self._lock:
            played = [attack(self.mode, s, self._rng) for s in range(self._arm_step, self._arm_step + self.chunk)]
            rows = [a for a, _ in played]
            what = played[0][1]
            raw = self.mode if what == self.mode else f"{self.mode}: {what}"
            self._arm_step += self.chunk
        return Inference([], raw=raw, action_dt_s=ARM.control_period_s, vectors=[ActionVector(r) for r in rows])
