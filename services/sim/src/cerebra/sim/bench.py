"""`python -m cerebra.sim.bench` (`cerebra bench sim`): physics, render, lidar, lockstep and realtime cost.

Progress goes to stdout; the last line is one JSON object:
physics_steps_per_s, render_ms_p50 (camera size from --width/--height), jpeg_ms_p50,
lidar_ms_p50, render_cpu_ms_mean (CPU of all threads per frame), lockstep_rtf (sim s per wall s,
camera + lidar every 0.1 s), lockstep_sim_s_per_cpu_s, realtime_cpu_frac (CPU seconds per wall second of a realtime run with camera + lidar at 10 Hz).
With an arm scenario (--scenario lift|stack|pick_place_can) it measures the arm instead: see cerebra.sim.arm.bench.
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import mujoco
import numpy as np

from cerebra.sim import scenarios
from cerebra.sim.embodiments import all_scenarios, for_scenario
from cerebra.sim.engine import EngineConfig, MobileEngine
from cerebra.sim.render import CameraRenderer
from cerebra.sim.world import World


def p50_ms(samples: list[float]) -> float:
    return round(float(np.median(samples)) * 1e3, 3)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="cerebra bench sim", description=__doc__)
    ap.add_argument("--scenario", default="stage2", choices=all_scenarios())
    ap.add_argument("--width", type=int, default=None, help="camera width (320 mobile base, 128 arm)")
    ap.add_argument("--height", type=int, default=None, help="camera height (240 mobile base, 128 arm)")
    ap.add_argument("--arm-steps", type=int, default=200, help="arm: lockstep steps measured")
    ap.add_argument("--frames", type=int, default=200, help="frames for the render/lidar figures")
    ap.add_argument("--lockstep-s", type=float, default=20.0, help="sim seconds of the lockstep run")
    ap.add_argument("--realtime-s", type=float, default=5.0, help="wall seconds of the realtime run")
    args = ap.parse_args(argv)
    own = for_scenario(args.scenario).bench   # another robot's bench (the arm's: cerebra.sim.arm.bench)
    if own is not None:
        print(json.dumps(own(args)))
        return 0
    args.width, args.height = args.width or 320, args.height or 240
    out: dict[str, float] = {}

    world = World(scenarios.generate(args.scenario, 0), args.width, args.height)
    world.set_twist(0.2, 0.5)
    world.step(500)
    n = 20000
    t0 = time.thread_time()  # single-threaded: CPU time equals wall time on an idle machine, robust on a busy one
    world.step(n)
    out["physics_steps_per_s"] = round(n / (time.thread_time() - t0))
    print(f"physics: {out['physics_steps_per_s']} steps/s (with contact + path bookkeeping)", flush=True)

    renderer = CameraRenderer(args.width, args.height)
    d = mujoco.MjData(world.model)
    d.qpos[:] = world.data.qpos
    mujoco.mj_kinematics(world.model, d)
    mujoco.mj_camlight(world.model, d)
    renders, jpegs, lidars = [], [], []
    cpu_render = 0.0
    for i in range(args.frames + 5):
        c0 = time.process_time()
        t0 = time.perf_counter()
        rgb = renderer.render(world.model, d, world.cam_id)
        r1 = time.perf_counter()
        if i >= 5:
            cpu_render += time.process_time() - c0  # all threads: llvmpipe rasterises on its own threads
        # JPEG and lidar run on this thread only: measure their CPU time (robust to a busy machine).
        t1 = time.thread_time()
        cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80])
        t2 = time.thread_time()
        if i >= 5:  # skip the first frames (context warm-up)
            renders.append(r1 - t0)
            jpegs.append(t2 - t1)
    renderer.close()
    for i in range(args.frames * 5):  # its own loop: a sweep costs tens of microseconds
        t0 = time.thread_time()
        world.lidar(d, 0.01 * i)
        lidars.append(time.thread_time() - t0)
    out["render_ms_p50"] = p50_ms(renders)
    out["jpeg_ms_p50"] = p50_ms(jpegs)
    out["lidar_ms_p50"] = p50_ms(lidars)
    out["render_cpu_ms_mean"] = round(cpu_render / args.frames * 1e3, 3)
    print(f"render {args.width}x{args.height}: p50 {out['render_ms_p50']} ms, jpeg {out['jpeg_ms_p50']} ms, "
          f"lidar {out['lidar_ms_p50']} ms", flush=True)

    cfg = EngineConfig(clock="lockstep", width=args.width, height=args.height)
    engine = MobileEngine(cfg, args.scenario, 0)
    steps = round(args.lockstep_s / 0.1)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(steps):
        engine.send_twist(0.2, 0.8 if (i // 30) % 2 else -0.8)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out["lockstep_rtf"] = round(engine.world.data.time / wall, 2)
    out["lockstep_sim_s_per_cpu_s"] = round(engine.world.data.time / cpu, 2)  # robust to a busy machine
    out["lockstep_step_ms"] = round(wall / steps * 1e3, 3)
    engine.stop()
    print(f"lockstep: {out['lockstep_rtf']}x real time ({out['lockstep_step_ms']} ms per 0.1 s control period)",
          flush=True)

    engine = MobileEngine(EngineConfig(clock="realtime", width=args.width, height=args.height), args.scenario, 0)
    sub = engine.broadcaster.subscribe(False)
    received = [0]
    done = threading.Event()

    def reader() -> None:
        while not done.is_set():
            if sub.get(0.2) is not None:
                received[0] += 1

    threading.Thread(target=reader, daemon=True).start()
    engine.start()
    time.sleep(0.5)
    cpu0, w0, s0 = os.times(), time.monotonic(), engine.world.data.time
    while time.monotonic() - w0 < args.realtime_s:
        engine.send_twist(0.2, 0.5)  # a 10 Hz driver, like the cerebellum
        time.sleep(0.1)
    cpu1, w1, s1 = os.times(), time.monotonic(), engine.world.data.time
    done.set()
    engine.stop()
    cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    out["realtime_cpu_frac"] = round(cpu / (w1 - w0), 3)
    out["realtime_rtf"] = round((s1 - s0) / (w1 - w0), 3)
    print(f"realtime: {out['realtime_cpu_frac'] * 100:.1f}% of one core, rtf {out['realtime_rtf']}, "
          f"{received[0]} observations", flush=True)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
