"""The real `cerebra-cerebellum` whose control loop hits a bug after a number of ticks.

Run: python cerebellum_crashing.py TICKS <cerebra-cerebellum arguments>. The controller's `step`
raises on tick TICKS; everything else is the unmodified service.
"""

from __future__ import annotations

import sys

from cerebra.cerebellum import control, server


def main() -> int:
    ticks_left = int(sys.argv[1])
    step = control.Controller.step

    def failing_step(self: control.Controller, inp: control.TickInput) -> control.Decision:
        nonlocal ticks_left
        ticks_left -= 1
        if ticks_left <= 0:
            raise RuntimeError("injected controller bug")
        return step(self, inp)

    control.Controller.step = failing_step  # type: ignore[method-assign]
    return server.main(sys.argv[2:])


if __name__ == "__main__":
    raise SystemExit(main())
