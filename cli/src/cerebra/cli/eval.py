"""`cerebra eval`: closed-loop evaluation of a brain backend on the real sim, cerebellum and brain.

It starts cerebra-sim (--clock lockstep), cerebra-brain (VLA_BACKEND=<backend>) and
cerebra-cerebellum (--lockstep) as processes on free ports (or uses a running stack with
--stack), then runs each episode as CONTRACTS.md says: Stop -> Reset(scenario, seed+i) ->
SetInstruction -> watch until reached / collision / time limit -> Stop.

Every observation's odometry (StreamObservations) and every control tick's decision source
(WatchStatus) are recorded, and the end of an episode is decided on sim time from those
records (evalmetrics.py), so in lockstep the same command gives the same JSON (bar wall time
and the wall-clock brain latencies).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

from cerebra.cli import evalmetrics as em
from cerebra.cli.planning import DEFAULT_REACH_M, shortest_path_length

BACKENDS = ("rule", "none", "adversarial", "local-model", "ollama", "cloud", "lerobot")
SCENARIOS = ("stage1", "stage2", "stage3", "stage4")
DEFAULT_INSTRUCTION = "go to the white cylinder"
# The service default asks the brain every 5 s (SPEC section 2); a visual servo needs more.
DEFAULT_EVAL_BRAIN_HZ = 2.0
SOURCE_NAMES = {1: "stop", 2: "hard_avoid", 3: "safety_slowdown", 4: "brain", 5: "fallback"}


def add_parser(p: argparse.ArgumentParser, _name: str = "eval") -> None:
    p.add_argument("--backend", default="rule", choices=BACKENDS,
                   help="brain backend (VLA_BACKEND); none = no brain, cerebellum fallback only")
    p.add_argument("--scenario", default="stage2", choices=SCENARIOS)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--instruction", default=DEFAULT_INSTRUCTION)
    p.add_argument("--brain-hz", type=float, default=DEFAULT_EVAL_BRAIN_HZ,
                   help=f"cerebellum brain request rate (default {DEFAULT_EVAL_BRAIN_HZ}; the service default is 0.2)")
    p.add_argument("--adversarial-mode", choices=("charge", "random"), default=None,
                   help="ADVERSARIAL_MODE for --backend adversarial (default: the brain's, charge)")
    p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                   help="extra environment for the started services (backend settings such as "
                        "LOCAL_MODEL_DIR, CLOUD_BASE_URL, CEREBELLUM_*); repeatable")
    p.add_argument("--realtime", action="store_true", help="run on the wall clock instead of lockstep")
    p.add_argument("--stack", default="",
                   help="use a running stack: sim=HOST:PORT,cerebellum=HOST:PORT[,brain=URL] "
                        "(its clock and brain are what they are)")
    p.add_argument("--json", dest="json_path", default="", metavar="FILE", help="write per-episode rows")
    p.add_argument("--plot", default="", metavar="FILE.png", help="top-down plot of every trajectory")
    p.add_argument("--log", default="", metavar="FILE", help="write the services' output here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--time-limit", type=float, default=0.0, metavar="S",
                   help="episode time limit in sim seconds (default: the scenario's, Arena.time_limit_s)")
    p.add_argument("--max-wall-s", type=float, default=0.0,
                   help="give up on an episode after this many wall seconds (default: 3x its time limit, min 120)")


# ---------------------------------------------------------------------------------------------
# The stack


@dataclass
class Stack:
    sim_addr: str
    cerebellum_addr: str
    brain_url: str = ""
    metrics: dict[str, str] = field(default_factory=dict)  # service -> metrics base URL
    group: object | None = None  # procs.ProcessGroup when we started it
    clock: str = "lockstep"

    def stop(self) -> None:
        if self.group is not None:
            self.group.stop()  # type: ignore[attr-defined]


def parse_stack(spec: str) -> Stack:
    parts = dict(item.split("=", 1) for item in spec.split(",") if "=" in item)
    unknown = set(parts) - {"sim", "cerebellum", "brain"}
    if unknown or "sim" not in parts or "cerebellum" not in parts:
        raise SystemExit(f"--stack wants sim=HOST:PORT,cerebellum=HOST:PORT[,brain=URL]; got {spec!r}")
    return Stack(parts["sim"], parts["cerebellum"], parts.get("brain", ""), clock="external")


def parse_env(items: Iterable[str]) -> dict[str, str]:
    env = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--env wants KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        env[k] = v
    return env


def start_stack(backend: str, realtime: bool, brain_hz: float, env: dict[str, str], log=None,
                scenario: str = "stage1") -> Stack:
    """Start sim, brain (unless backend none) and cerebellum as processes on free ports."""
    from cerebra.cli.procs import ProcessGroup, brain_process, cerebellum_process, sim_process

    group = ProcessGroup(log=log)
    clock = "realtime" if realtime else "lockstep"
    try:
        sim, sim_addr, sim_metrics = sim_process(clock=clock, scenario=scenario, env=env)
        group.add(sim, wait_s=120)
        metrics = {"sim": sim_metrics}
        brain_url = ""
        if backend != "none":
            brain, brain_url = brain_process(backend, env=env)
            metrics["brain"] = brain_url
            group.add(brain, wait_s=300)
        cerebellum, cb_addr, metrics["cerebellum"] = cerebellum_process(
            sim_addr=sim_addr, brain_url=brain_url, brain_hz=brain_hz, lockstep=not realtime, env=env)
        group.add(cerebellum, wait_s=60)
    except BaseException:
        group.stop()
        raise
    return Stack(sim_addr, cb_addr, brain_url, metrics, group, clock)


# ---------------------------------------------------------------------------------------------
# Recorders: every observation and every control tick, per episode


class Recorder:
    """Background subscribers to the sim's observations and the cerebellum's per-tick status."""

    def __init__(self, sim_channel, cb_channel) -> None:
        from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2, sim_pb2_grpc

        self._lock = threading.Condition()
        self.samples: dict[str, list[em.Sample]] = {}
        self.last_seq: dict[str, int] = {}
        self.obs_gaps: dict[str, int] = {}
        self.ticks: dict[str, dict[float, tuple[str, str]]] = {}  # episode -> sim_time -> (source, instruction id)
        self.brain: dict[str, list[tuple[float, float, str]]] = {}  # episode -> (sim_time, ms, instruction id)
        self._last_counts: tuple[int, int] | None = None
        self._last_tick_count: int | None = None
        self.ticks_missed: dict[str, int] = {}
        self._obs_stream = sim_pb2_grpc.SimStub(sim_channel).StreamObservations(
            sim_pb2.StreamObservationsRequest(omit_image=True))
        self._status_stream = cerebellum_pb2_grpc.CerebellumStub(cb_channel).WatchStatus(
            cerebellum_pb2.WatchStatusRequest(min_interval_s=0.0))
        self.errors: list[str] = []
        self._threads = [threading.Thread(target=self._pump_obs, name="eval-obs", daemon=True),
                         threading.Thread(target=self._pump_status, name="eval-status", daemon=True)]
        for t in self._threads:
            t.start()

    def _pump_obs(self) -> None:
        import grpc

        try:
            for obs in self._obs_stream:
                o = obs.odom
                s = em.Sample(obs.sim_time, o.x, o.y, o.yaw, o.v, o.omega)
                with self._lock:
                    ep = obs.episode_id
                    last = self.last_seq.get(ep)
                    if last is not None and obs.seq > last + 1:
                        self.obs_gaps[ep] = self.obs_gaps.get(ep, 0) + int(obs.seq - last - 1)
                    self.last_seq[ep] = obs.seq
                    self.samples.setdefault(ep, []).append(s)
                    self._lock.notify_all()
        except grpc.RpcError as err:
            if err.code() != grpc.StatusCode.CANCELLED:
                self.errors.append(f"observation stream: {err.code().name} {err.details()}")

    def _pump_status(self) -> None:
        import grpc

        try:
            for st in self._status_stream:
                with self._lock:
                    ep = st.episode_id
                    if st.instruction_id:
                        self.ticks.setdefault(ep, {})[round(st.sim_time, 6)] = (
                            SOURCE_NAMES.get(st.source, "unspecified"), st.instruction_id)
                    counts = (st.brain_requests, st.brain_failures)
                    prev = self._last_counts
                    if prev is not None and counts[0] > prev[0] and counts[1] == prev[1] and st.brain_latency_ms > 0:
                        self.brain.setdefault(ep, []).append((st.sim_time, st.brain_latency_ms, st.instruction_id))
                    self._last_counts = counts
                    # A watcher that falls 256 ticks behind loses the oldest statuses: count what we missed.
                    n = st.loop.ticks
                    if self._last_tick_count is not None and n > self._last_tick_count + 1 and st.instruction_id:
                        self.ticks_missed[ep] = self.ticks_missed.get(ep, 0) + int(n - self._last_tick_count - 1)
                    self._last_tick_count = n
                    self._lock.notify_all()
        except grpc.RpcError as err:
            if err.code() != grpc.StatusCode.CANCELLED:
                self.errors.append(f"status stream: {err.code().name} {err.details()}")

    def episode(self, ep: str) -> tuple[list[em.Sample], dict[float, tuple[str, str]], list[tuple[float, float, str]]]:
        with self._lock:
            return list(self.samples.get(ep, [])), dict(self.ticks.get(ep, {})), list(self.brain.get(ep, []))

    def latest(self, ep: str) -> em.Sample | None:
        with self._lock:
            s = self.samples.get(ep)
            return s[-1] if s else None

    def wait(self, timeout_s: float) -> None:
        with self._lock:
            self._lock.wait(timeout_s)

    def forget(self, ep: str) -> None:
        with self._lock:
            self.samples.pop(ep, None)
            self.ticks.pop(ep, None)
            self.brain.pop(ep, None)
            self.last_seq.pop(ep, None)
            self.obs_gaps.pop(ep, None)
            self.ticks_missed.pop(ep, None)

    def close(self) -> None:
        self._obs_stream.cancel()
        self._status_stream.cancel()


# ---------------------------------------------------------------------------------------------
# Episodes


@dataclass
class EpisodeRun:
    trace: em.Trace
    arena: object  # sim_pb2.Arena
    result: em.EpisodeResult
    wall_s: float
    obs_gaps: int
    ticks_missed: int = 0


class Evaluator:
    def __init__(self, stack: Stack, instruction: str = DEFAULT_INSTRUCTION, max_wall_s: float = 0.0,
                 time_limit_s: float = 0.0) -> None:
        import grpc

        from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2, sim_pb2_grpc

        self.pb_sim, self.pb_cb = sim_pb2, cerebellum_pb2
        self.stack = stack
        self.instruction = instruction
        self.max_wall_s = max_wall_s
        self.time_limit_s = time_limit_s
        self.sim_channel = grpc.insecure_channel(stack.sim_addr)
        self.cb_channel = grpc.insecure_channel(stack.cerebellum_addr)
        self.sim = sim_pb2_grpc.SimStub(self.sim_channel)
        self.cb = cerebellum_pb2_grpc.CerebellumStub(self.cb_channel)
        self.recorder = Recorder(self.sim_channel, self.cb_channel)

    def close(self) -> None:
        self.recorder.close()
        self.sim_channel.close()
        self.cb_channel.close()

    def _gt(self):
        return self.sim.GetGroundTruth(self.pb_sim.GetGroundTruthRequest(), timeout=10)

    def _status(self):
        return self.cb.GetStatus(self.pb_cb.GetStatusRequest(), timeout=10)

    def stop_and_settle(self, timeout_s: float = 10.0) -> None:
        """Stop, then wait until the cerebellum has sent its stop twist and the sim stands still."""
        self.cb.Stop(self.pb_cb.StopRequest(), timeout=10)
        deadline = time.monotonic() + timeout_s
        last_t = None
        stable = 0
        while time.monotonic() < deadline:
            st, gt = self._status(), self._gt()
            twist_zero = st.last_twist.linear_x == 0.0 and st.last_twist.angular_z == 0.0
            if self.stack.clock == "realtime" or (self.stack.clock == "external" and not st.lockstep):
                if twist_zero and not st.instruction and gt.speed < em.REST_V:
                    return
            else:
                stable = stable + 1 if (twist_zero and not st.instruction and gt.sim_time == last_t) else 0
                if stable >= 2:
                    return
            last_t = gt.sim_time
            time.sleep(0.02)

    def run_episode(self, scenario: str, seed: int, retry: int = 0) -> EpisodeRun:
        wall0 = time.monotonic()
        self.stop_and_settle()
        resp = self.sim.Reset(self.pb_sim.ResetRequest(scenario=scenario, seed=seed), timeout=60)
        ep, arena = resp.episode_id, resp.arena
        # The instruction's first tick must use the new episode's first observation. An idle
        # lockstep cerebellum does not tick (its status keeps the old episode), so wait until the
        # observation has reached this process's stream (the cerebellum's is as fast) and a bit more;
        # a tick on the old episode is detected below and the episode is run again.
        deadline = time.monotonic() + 30
        while self.recorder.latest(ep) is None:
            if time.monotonic() > deadline:
                raise RuntimeError("no observation of the new episode arrived from the sim")
            self.recorder.wait(0.01)
        gt0 = self._gt()
        reach = gt0.reach or DEFAULT_REACH_M
        # SPL reference: static geometry (moving obstacles of stage3 are left out: they move away).
        ref = type(arena)()
        ref.CopyFrom(arena)
        del ref.obstacles[:]
        ref.obstacles.extend([o for o in arena.obstacles if not o.moving])
        shortest = shortest_path_length(ref, reach=reach)
        limit = self.time_limit_s or arena.time_limit_s or 60.0
        time.sleep(0.05)
        old_ep = self._status().episode_id
        ack = self.cb.SetInstruction(self.pb_cb.SetInstructionRequest(text=self.instruction, id=f"eval-{seed}"),
                                     timeout=10)
        instr_id = ack.id
        max_wall = self.max_wall_s or max(120.0, 3 * limit)
        t_contact = math.inf
        polls: list[tuple[float, dict[str, tuple[float, float]]]] = []  # (sim time, moving obstacle centres)
        next_gt = 0.0
        checked = 0
        end_t: float | None = None
        last_progress = (time.monotonic(), -1.0)
        trace_probe = em.Trace(scenario, seed, ep, arena.target.x, arena.target.y, arena.target.radius, reach,
                               limit, shortest)
        while True:
            samples = self.recorder.episode(ep)[0]
            for s in samples[checked:]:
                if s.t >= t_contact or em.is_reached(trace_probe, s) or s.t >= limit - 1e-9:
                    end_t = min(s.t, t_contact)
                    break
            checked = len(samples)
            now = time.monotonic()
            if end_t is None and now >= next_gt:
                gt = self._gt()
                if gt.episode_id == ep:
                    polls.append((gt.sim_time, {o.name: (o.x, o.y) for o in gt.obstacles if o.moving}))
                if gt.episode_id == ep and gt.collisions:
                    t_contact = gt.collisions[0].sim_time
                    end_t = t_contact if samples and samples[-1].t >= t_contact else None
                next_gt = now + 0.02
            if end_t is not None and samples and samples[-1].t >= end_t:
                break
            latest_t = samples[-1].t if samples else -1.0
            if latest_t > last_progress[1]:
                last_progress = (now, latest_t)
            elif now - last_progress[0] > 30.0:
                raise RuntimeError(f"episode {scenario}/{seed}: sim time stuck at {latest_t:.1f}s for 30 s")
            if now - wall0 > max_wall:
                raise RuntimeError(f"episode {scenario}/{seed}: over {max_wall:.0f} s of wall time")
            self.recorder.wait(0.01)
        # Let the cerebellum's status for ticks before the end arrive, then stop the robot.
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            ticks = self.recorder.episode(ep)[1]
            if any(t >= end_t - 0.1 - 1e-6 for t in ticks):
                break
            self.recorder.wait(0.02)
        self.stop_and_settle()
        gt = self._gt()
        samples, ticks, brain = self.recorder.episode(ep)
        moving = {o.name for o in gt.obstacles if o.moving} | {o.name for o in arena.obstacles if o.moving}

        def where(name: str, t: float) -> tuple[float, float] | None:
            """The moving obstacle's centre from the ground-truth poll nearest in sim time to t."""
            near = [(abs(pt - t), pos[name]) for pt, pos in polls if name in pos]
            return min(near)[1] if near else None

        trace = em.Trace(
            scenario, seed, ep, arena.target.x, arena.target.y, arena.target.radius, reach, limit, shortest,
            start=(round(arena.start.x, 4), round(arena.start.y, 4), round(arena.start.yaw, 4)),
            samples=samples,
            contacts=[em.Contact(c.sim_time, getattr(c, "with"), getattr(c, "with") in moving,
                                 where(getattr(c, "with"), c.sim_time) if getattr(c, "with") in moving else None)
                      for c in gt.collisions] if gt.episode_id == ep else [],
            ticks=[em.Tick(t, src) for t, (src, iid) in sorted(ticks.items()) if iid == instr_id],
            brain_latencies_ms=[(t, ms) for t, ms, iid in brain if iid == instr_id])
        gaps = self.recorder.obs_gaps.get(ep, 0)
        missed = self.recorder.ticks_missed.get(ep, 0)
        stale = old_ep != ep and any(iid == instr_id for _, iid in self.recorder.episode(old_ep)[1].values())
        self.recorder.forget(ep)
        if gaps and self.stack.clock == "lockstep" and retry < 2:
            # This process's stream fell behind (the sim keeps only the newest observation per
            # watcher); the trajectory is deterministic, so a rerun records it whole.
            print(f"warning: {scenario}/{seed}: {gaps} observations missed; running it again", file=sys.stderr)
            return self.run_episode(scenario, seed, retry + 1)
        if stale:
            if retry >= 3:
                raise RuntimeError(f"episode {scenario}/{seed}: the cerebellum kept ticking on the old episode")
            print(f"warning: {scenario}/{seed}: first tick used the previous episode; running it again",
                  file=sys.stderr)
            return self.run_episode(scenario, seed, retry + 1)
        return EpisodeRun(trace, arena, em.score(trace), time.monotonic() - wall0, gaps, missed)


# ---------------------------------------------------------------------------------------------
# Output


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, enabled: bool = True) -> None:
        self.total, self.enabled, self.done = total, enabled, 0
        self.tty = sys.stderr.isatty()
        self.t0 = time.monotonic()

    def update(self, run: EpisodeRun | None, successes: int, collisions: int) -> None:
        if not self.enabled:
            return
        if run is not None:
            self.done += 1
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        last = f" | seed {run.result.seed}: {run.result.outcome}" if run else ""
        line = (f"eval [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                f"success {successes} collisions {collisions} {time.monotonic() - self.t0:5.1f}s{last}")
        if self.tty:
            sys.stderr.write("\r" + line.ljust(110))
            if self.done == self.total:
                sys.stderr.write("\n")
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def table(results: list[em.EpisodeResult], summary: dict) -> str:
    head = f"{'seed':>5} {'outcome':<9} {'time_s':>7} {'path_m':>7} {'short_m':>7} {'spl':>5} {'coll':>4} {'brain%':>6}"
    lines = [head, "-" * len(head)]
    for r in results:
        brain_share = 100.0 * r.sources.get("brain", 0) / r.ticks if r.ticks else 0.0
        t = f"{r.time_to_goal_s:.1f}" if r.time_to_goal_s is not None else f"({r.sim_s:.1f})"
        lines.append(f"{r.seed:>5} {r.outcome:<9} {t:>7} {r.path_length_m:>7.2f} {r.shortest_path_m:>7.2f} "
                     f"{r.spl:>5.2f} {r.collisions:>4} {brain_share:>6.1f}")
    lines.append("-" * len(head))
    share = ", ".join(f"{k} {100 * v:.1f}%" for k, v in summary["decision_share"].items())
    mtg = summary["mean_time_to_goal_s"]
    lines.append(f"success {100 * summary['success_rate']:.1f}%  SPL {summary['spl']:.3f}  "
                 f"collisions {summary['collisions']} ({summary['collisions_robot_caused']} robot-caused)  "
                 f"time to goal {mtg if mtg is not None else '-'} s")
    lat50, lat95 = summary["brain_latency_ms_p50"], summary["brain_latency_ms_p95"]
    lines.append(f"decisions: {share or '-'}  brain latency p50 {lat50} ms p95 {lat95} ms")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise SystemExit("--episodes must be at least 1")
    env = parse_env(args.env)
    if args.adversarial_mode:
        env["ADVERSARIAL_MODE"] = args.adversarial_mode
    log = open(args.log, "w") if args.log else None
    wall0 = time.monotonic()
    if args.stack:
        stack = parse_stack(args.stack)
    else:
        if not args.quiet:
            print(f"starting sim, {'brain, ' if args.backend != 'none' else ''}cerebellum "
                  f"({'realtime' if args.realtime else 'lockstep'}) ...", file=sys.stderr)
        stack = start_stack(args.backend, args.realtime, args.brain_hz, env, log=log, scenario=args.scenario)
    runs: list[EpisodeRun] = []
    try:
        ev = Evaluator(stack, args.instruction, args.max_wall_s, args.time_limit)
        try:
            progress = Progress(args.episodes, not args.quiet)
            for i in range(args.episodes):
                r = ev.run_episode(args.scenario, args.seed + i)
                runs.append(r)
                progress.update(r, sum(x.result.success for x in runs), sum(x.result.collisions for x in runs))
            errors = list(ev.recorder.errors)
        finally:
            ev.close()
    finally:
        stack.stop()
        if log:
            log.close()
    results = [r.result for r in runs]
    summary = em.summarize(results)
    out = {
        **summary,
        "backend": args.backend, "scenario": args.scenario, "seed": args.seed,
        "clock": "realtime" if args.realtime else ("lockstep" if stack.clock != "external" else "external"),
        "brain_hz": args.brain_hz if not args.stack else None,
        "instruction": args.instruction,
        "time_limit_s": args.time_limit or None,
        "wall_s": round(time.monotonic() - wall0, 2),
    }
    if args.adversarial_mode or args.backend == "adversarial":
        out["adversarial_mode"] = args.adversarial_mode or env.get("ADVERSARIAL_MODE", "charge")
    gaps = sum(r.obs_gaps for r in runs)
    if gaps:
        out["observations_missed"] = gaps
        print(f"warning: the eval missed {gaps} observations; metrics may be less exact", file=sys.stderr)
    missed = sum(r.ticks_missed for r in runs)
    if missed:
        # Not part of the deterministic figures: it depends on scheduling, like wall_s.
        out["status_ticks_missed"] = missed
        print(f"warning: {missed} cerebellum status ticks were not seen (a watcher 256 ticks behind loses the "
              "oldest); decision shares count the ticks seen", file=sys.stderr)
    for e in errors:
        print(f"warning: {e}", file=sys.stderr)
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump({"summary": out, "episodes": [r.row() for r in results]}, f, indent=1)
    if args.plot:
        from cerebra.cli.evalplot import plot_episodes

        plot_episodes([(r.arena, r.result) for r in runs], args.plot,
                      title=f"{args.backend} on {args.scenario}: success {100 * summary['success_rate']:.0f}%, "
                            f"SPL {summary['spl']:.2f}, collisions {summary['collisions']}")
    print(table(results, summary))
    print(json.dumps(out))
    return 0
