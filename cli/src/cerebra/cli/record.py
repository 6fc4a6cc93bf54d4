"""`cerebra record`: record a LeRobotDataset (v3) of closed-loop driving in the sim.

Two sources:
- `expert` (default): starts its own lockstep `cerebra-sim` (or uses `--sim-addr`) and drives
  with the privileged expert (A* + pure pursuit on ground truth, cerebellum limits);
- `stack`: records what a running stack does (any brain): for each seed it resets the sim,
  sets the instruction on the cerebellum and pairs every observation with the twist the
  cerebellum sent for it (from its status stream), until reached / collision / time limit.

Only successful, collision-free episodes are kept. Re-running on the same `--out` resumes:
seeds already recorded or rejected there are skipped (see `cerebra_record.json`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SIDE_CAR = "cerebra_record.json"
FPS = 10
SCAN_NAMES = ["front_min_m", "left_min_m", "right_min_m", "global_min_m"]
# observation.state layouts (--state): odometry velocities + the scan summary's minima, or the minima only
# (for a brain that gets no odometry in sensor_context).
STATE_LAYOUTS = {"odom_scan": ["odom_v", "odom_omega", *SCAN_NAMES], "scan": SCAN_NAMES}
ACTION_NAMES = ["linear_x", "angular_z"]
# Wordings of the one task; each episode gets one (chosen from its seed) so a language-conditioned
# policy does not overfit a single sentence.
TASKS = [
    "go to the white cylinder",
    "drive to the white cylinder",
    "find the white cylinder and stop next to it",
    "navigate to the white cylinder",
    "move to the white cylinder",
    "head for the white cylinder",
    "approach the white cylinder",
    "go to the white target",
    "reach the white cylinder and stop",
    "get close to the white cylinder",
    "drive up to the white post",
    "go find the white cylinder",
]


class RecordError(Exception):
    """A user-facing problem (bad output dir, sim not reachable, ...): printed without a traceback."""


# ---------------------------------------------------------------- observation -> features


def scan_minima(scan: Any) -> tuple[float, float, float, float]:
    """(front, left, right, global) minima of a `cerebra.v1.LaserScan`, computed by the same code as
    the cerebellum's summary (`cerebra.common.scan`); no hit -> range_max."""
    from cerebra.common.scan import clean_ranges, sector_masks, sector_min

    ranges = np.asarray(scan.ranges, dtype=np.float64)
    rmax = float(scan.range_max) if scan.range_max > 0 else math.inf
    default = rmax if math.isfinite(rmax) else 3.5
    if ranges.size == 0:
        return default, default, default, default
    inc = float(scan.angle_increment or (2 * math.pi / ranges.size))
    front, left, right = sector_masks(ranges.size, float(scan.angle_min), inc)
    r, valid = clean_ranges(ranges, float(scan.range_min), rmax)
    glob = float(r[valid].min()) if valid.any() else default
    return sector_min(r, front, default), sector_min(r, left, default), sector_min(r, right, default), glob


def observation_state(obs: Any, layout: str = "odom_scan") -> np.ndarray:
    """observation.state: odometry v, omega (layout odom_scan) and the scan summary's four minima (float32)."""
    minima = list(scan_minima(obs.scan))
    values = [obs.odom.v, obs.odom.omega, *minima] if layout == "odom_scan" else minima
    return np.array(values, dtype=np.float32)


def decode_image(jpeg: bytes, size: tuple[int, int] | None) -> np.ndarray:
    """RGB uint8 HxWx3, resized to (width, height) when asked (area interpolation)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise RecordError("the sim sent a frame that is not a JPEG")
    if size and (img.shape[1], img.shape[0]) != size:
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def dataset_features(width: int, height: int, layout: str = "odom_scan") -> dict[str, dict[str, Any]]:
    names = STATE_LAYOUTS[layout]
    return {
        "observation.images.front": {"dtype": "image", "shape": (height, width, 3),
                                     "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (len(names),), "names": names},
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
    }


def task_for(seed: int) -> str:
    return TASKS[(seed * 7919) % len(TASKS)]


# ---------------------------------------------------------------- sim client


class SimClient:
    """Lockstep-aware sim client: keeps the latest observation from the stream and waits for a given seq."""

    def __init__(self, addr: str) -> None:
        import grpc

        from cerebra.v1 import sim_pb2, sim_pb2_grpc

        self.pb = sim_pb2
        self.channel = grpc.insecure_channel(addr)
        self.stub = sim_pb2_grpc.SimStub(self.channel)
        self._cond = threading.Condition()
        self._latest: Any = None
        self._stream: Any = None
        self._closed = False
        self._error: Exception | None = None
        self._thread = threading.Thread(target=self._pump, name="sim-stream", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        import grpc

        try:
            self._stream = self.stub.StreamObservations(self.pb.StreamObservationsRequest())
            for obs in self._stream:
                with self._cond:
                    self._latest = obs
                    self._cond.notify_all()
        except grpc.RpcError as err:
            if not self._closed:
                self._error = err
            with self._cond:
                self._cond.notify_all()

    def wait_obs(self, pred: Any, timeout_s: float) -> Any | None:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not (self._latest is not None and pred(self._latest)):
                left = deadline - time.monotonic()
                if left <= 0 or self._error is not None:
                    return None
                self._cond.wait(left)
            return self._latest

    def reset(self, scenario: str, seed: int) -> tuple[Any, Any]:
        """Reset and return (arena, first observation of the new episode)."""
        resp = self.stub.Reset(self.pb.ResetRequest(scenario=scenario, seed=seed), timeout=30)
        ep = resp.episode_id
        obs = self.wait_obs(lambda o: o.episode_id == ep, 3.0)
        if obs is None:
            # the stream may have subscribed after Reset published: a zero twist publishes another
            self.stub.SendTwist(self.pb.Twist(), timeout=10)
            obs = self.wait_obs(lambda o: o.episode_id == ep, 10.0)
        if obs is None:
            raise RecordError(f"no observation from the sim after Reset ({self._error or 'timeout'})")
        return resp.arena, obs

    def step(self, v: float, w: float) -> tuple[Any, Any]:
        """Send a twist (lockstep: the sim advances one period) and return (ack, the observation it published)."""
        ack = self.stub.SendTwist(self.pb.Twist(linear_x=v, angular_z=w), timeout=10)
        obs = self.wait_obs(lambda o: o.seq >= ack.seq, 10.0)
        if obs is None:
            raise RecordError(f"no observation from the sim after SendTwist ({self._error or 'timeout'})")
        return ack, obs

    def ground_truth(self) -> Any:
        return self.stub.GetGroundTruth(self.pb.GetGroundTruthRequest(), timeout=10)

    def close(self) -> None:
        self._closed = True
        if self._stream is not None:
            self._stream.cancel()
        self.channel.close()


# ---------------------------------------------------------------- episodes


@dataclass
class Episode:
    seed: int
    task: str
    frames: list[dict[str, Any]] = field(default_factory=list)
    outcome: str = ""
    sim_time: float = 0.0
    path_length: float = 0.0


def _frame(obs: Any, action: tuple[float, float], task: str, size: tuple[int, int], layout: str) -> dict[str, Any]:
    return {
        "observation.images.front": decode_image(obs.frame.jpeg, size),
        "observation.state": observation_state(obs, layout),
        "action": np.array(action, dtype=np.float32),
        "task": task,
    }


def run_expert_episode(sim: SimClient, scenario: str, seed: int, size: tuple[int, int], layout: str,
                       tail_frames: int) -> Episode:
    """One expert episode in a lockstep sim: reached + collision-free -> outcome 'success'."""
    from cerebra.cli.expert import Expert

    ep = Episode(seed, task_for(seed))
    arena, obs = sim.reset(scenario, seed)
    expert = Expert(arena)
    limit = float(arena.time_limit_s or 60.0)
    at_rest_frames = -1
    while True:
        gt = sim.ground_truth()
        if gt.collisions:
            ep.outcome = f"collision with {getattr(gt.collisions[0], 'with')}"
            break
        if gt.reached and at_rest_frames < 0:
            at_rest_frames = 0
        if at_rest_frames >= tail_frames:
            ep.outcome = "success"
            break
        if gt.sim_time >= limit:
            ep.outcome = "time limit"
            break
        obstacles = list(gt.obstacles) if expert.moving else None
        if at_rest_frames >= 0:
            cmd = (0.0, 0.0)
            at_rest_frames += 1
        else:
            cmd = expert.act(gt.robot.x, gt.robot.y, gt.robot.yaw, gt.distance_to_target, gt.sim_time, obstacles)
        ack, next_obs = sim.step(*cmd)
        ep.frames.append(_frame(obs, (ack.linear_x, ack.angular_z), ep.task, size, layout))
        obs = next_obs
        ep.sim_time, ep.path_length = gt.sim_time, gt.path_length
    return ep


class StackRecorder:
    """Pairs sim observations with the cerebellum's twists for them (matched on sim time)."""

    def __init__(self, sim: SimClient, cerebellum_addr: str) -> None:
        import grpc

        from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

        self.sim = sim
        self.cpb = cerebellum_pb2
        self.channel = grpc.insecure_channel(cerebellum_addr)
        self.stub = cerebellum_pb2_grpc.CerebellumStub(self.channel)
        try:
            self.stub.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=5)
        except grpc.RpcError as err:
            raise RecordError(f"cannot reach the cerebellum at {cerebellum_addr}: {err.code().name}") from None
        self.statuses: queue.Queue[Any] = queue.Queue()
        self._watch = self.stub.WatchStatus(cerebellum_pb2.WatchStatusRequest(min_interval_s=0.0))
        threading.Thread(target=self._pump, name="cerebellum-status", daemon=True).start()
        self.obs_by_time: dict[tuple[str, int], Any] = {}
        threading.Thread(target=self._pump_obs, name="sim-obs-buffer", daemon=True).start()

    def _pump(self) -> None:
        import grpc

        try:
            for st in self._watch:
                self.statuses.put(st)
        except grpc.RpcError:
            pass

    def _pump_obs(self) -> None:
        last = -1
        while True:
            obs = self.sim.wait_obs(lambda o, last=last: o.seq != last, 3600.0)
            if obs is None:
                return
            last = obs.seq
            self.obs_by_time[(obs.episode_id, round(obs.sim_time * 1000))] = obs
            if len(self.obs_by_time) > 400:
                for k in list(self.obs_by_time)[:200]:
                    self.obs_by_time.pop(k, None)

    def run_episode(self, scenario: str, seed: int, size: tuple[int, int], layout: str,
                    wall_timeout_s: float) -> Episode:
        ep = Episode(seed, task_for(seed))
        self.stub.Stop(self.cpb.StopRequest(), timeout=10)
        arena, _ = self.sim.reset(scenario, seed)
        episode_id = self.sim.ground_truth().episode_id
        while not self.statuses.empty():
            self.statuses.get_nowait()
        self.stub.SetInstruction(self.cpb.SetInstructionRequest(text=ep.task), timeout=10)
        limit = float(arena.time_limit_s or 60.0)
        deadline = time.monotonic() + wall_timeout_s
        try:
            while True:
                if time.monotonic() > deadline:
                    ep.outcome = "wall-clock timeout"
                    break
                try:
                    st = self.statuses.get(timeout=1.0)
                except queue.Empty:
                    continue
                if st.episode_id != episode_id or not st.instruction:
                    continue
                obs = self._obs_at(episode_id, st.sim_time)
                if obs is None:
                    continue
                twist = (st.last_twist.linear_x, st.last_twist.angular_z)
                ep.frames.append(_frame(obs, twist, ep.task, size, layout))
                gt = self.sim.ground_truth()
                ep.sim_time, ep.path_length = gt.sim_time, gt.path_length
                if gt.collisions:
                    ep.outcome = f"collision with {getattr(gt.collisions[0], 'with')}"
                    break
                if gt.reached:
                    ep.outcome = "success"
                    break
                if gt.sim_time >= limit:
                    ep.outcome = "time limit"
                    break
        finally:
            self.stub.Stop(self.cpb.StopRequest(), timeout=10)
        return ep

    def _obs_at(self, episode_id: str, sim_time: float) -> Any | None:
        key = round(sim_time * 1000)
        for _ in range(20):
            for k in (key, key - 1, key + 1):
                obs = self.obs_by_time.get((episode_id, k))
                if obs is not None:
                    return obs
            time.sleep(0.005)
        return None

    def close(self) -> None:
        self._watch.cancel()
        self.channel.close()


# ---------------------------------------------------------------- dataset


class Sidecar:
    """What this recorder did in a dataset dir: which seeds were kept or rejected (for resuming)."""

    def __init__(self, path: Path, data: dict[str, Any]) -> None:
        self.path, self.data = path, data

    @classmethod
    def load(cls, root: Path) -> Sidecar | None:
        p = root / SIDE_CAR
        if not p.exists():
            return None
        try:
            return cls(p, json.loads(p.read_text()))
        except (OSError, json.JSONDecodeError) as err:
            raise RecordError(f"{p} is unreadable ({err}); remove it or choose another --out") from None

    def done(self) -> set[int]:
        return {int(s) for s in self.data["kept"]} | {int(s) for s in self.data["rejected"]}

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1, sort_keys=True))
        os.replace(tmp, self.path)


def open_dataset(out: Path, args: argparse.Namespace, size: tuple[int, int]) -> tuple[Any, Sidecar]:
    """Create a new dataset at `out`, or resume the one there; refuse anything else with a clear message."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if out.exists() and not out.is_dir():
        raise RecordError(f"--out {out} exists and is not a directory")
    info = out / "meta" / "info.json"
    sidecar = Sidecar.load(out) if out.is_dir() else None
    if info.exists():
        if sidecar is None:
            raise RecordError(f"--out {out} holds a LeRobot dataset that cerebra record did not write "
                              f"(no {SIDE_CAR}); choose another --out")
        meta = sidecar.data
        want = {"scenario": args.scenario, "source": args.source, "image_size": list(size), "state": args.state}
        have = {k: meta.get(k) for k in want}
        if have != want:
            raise RecordError(f"--out {out} was recorded with {have}, not {want}; use another --out")
        if meta.get("pending") is not None:
            # interrupted between save_episode and the sidecar write: that seed's episode is in the data
            meta["kept"][str(meta["pending"])] = meta.get("pending_episode", -1)
            meta["pending"] = None
            sidecar.save()
        try:
            ds = LeRobotDataset.resume(meta["repo_id"], root=out, video_backend="pyav")
            _ = ds.meta.total_episodes
        except Exception as err:  # pyarrow.ArrowInvalid & co: a recorder killed before it finalised
            raise RecordError(f"--out {out} cannot be resumed: {type(err).__name__}: {err}. A recording stopped "
                              "with Ctrl-C or SIGTERM is finalised and resumable; one killed hard (SIGKILL, "
                              "crash) leaves its last data file without a footer: record into a new --out") from None
        features = ds.meta.features
        expected = dataset_features(*size, args.state)
        for key, spec in expected.items():
            if key not in features or tuple(features[key]["shape"]) != tuple(spec["shape"]):
                raise RecordError(f"--out {out}: feature {key} differs from what this recorder writes")
        if ds.meta.total_episodes != len(meta["kept"]):
            print(f"warning: {out} has {ds.meta.total_episodes} episodes but {SIDE_CAR} lists "
                  f"{len(meta['kept'])} kept seeds", file=sys.stderr)
        return ds, sidecar
    if out.is_dir() and any(out.iterdir()):
        raise RecordError(f"--out {out} is a non-empty directory without a dataset (no meta/info.json); "
                          "choose a new or empty directory, or an existing cerebra recording to resume")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.is_dir():
            out.rmdir()  # LeRobotDataset.create wants to make the directory itself
        if not os.access(out.parent, os.W_OK):
            raise PermissionError(f"{out.parent} is not writable")
    except OSError as err:
        raise RecordError(f"--out {out}: cannot create it ({err})") from None
    repo_id = args.repo_id or f"cerebra/{args.scenario}_{args.source}"
    ds = LeRobotDataset.create(repo_id, fps=FPS, features=dataset_features(*size, args.state), root=out,
                               robot_type="cerebra_turtlebot3_waffle", use_videos=False,
                               metadata_buffer_size=1, video_backend="pyav")
    sidecar = Sidecar(out / SIDE_CAR, {"repo_id": repo_id, "scenario": args.scenario, "source": args.source,
                                       "image_size": list(size), "fps": FPS, "state": args.state,
                                       "state_names": STATE_LAYOUTS[args.state],
                                       "action_names": ACTION_NAMES, "kept": {}, "rejected": {},
                                       "pending": None})
    sidecar.save()
    return ds, sidecar


# ---------------------------------------------------------------- CLI


def _parse_size(text: str) -> tuple[int, int] | None:
    if text in ("", "0", "native"):
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 96x72, got {text!r}") from None
    if not (8 <= w <= 4096 and 8 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"image size {text} out of range")
    return w, h


def add_parser(p: argparse.ArgumentParser, name: str) -> None:
    p.add_argument("--scenario", default="stage2", help="stage1..stage4 (default stage2)")
    p.add_argument("--episodes", type=int, default=20, help="successful episodes to keep (default 20)")
    p.add_argument("--seed", type=int, default=0, help="first seed; seeds are tried in order (default 0)")
    p.add_argument("--out", required=True, type=Path, help="dataset directory (new, empty, or one to resume)")
    p.add_argument("--source", choices=["expert", "stack"], default="expert",
                   help="expert: privileged planner in a lockstep sim; stack: record the running stack")
    p.add_argument("--image-size", type=_parse_size, default=None, metavar="WxH",
                   help="store frames at this size, e.g. 96x72 for CPU training (default: the sim's)")
    p.add_argument("--state", choices=sorted(STATE_LAYOUTS), default="odom_scan",
                   help="observation.state layout: odom_scan = [v, omega, front, left, right, global minima] "
                        "(default), scan = the four minima only")
    p.add_argument("--repo-id", default="", help="dataset repo id stored in the metadata (default cerebra/<scenario>_<source>)")
    p.add_argument("--max-attempts", type=int, default=0,
                   help="give up after this many seeds were tried (default 2*episodes+10)")
    p.add_argument("--tail-frames", type=int, default=5,
                   help="expert: frames kept at rest after reaching, so a policy learns to stay stopped (default 5)")
    p.add_argument("--sim-addr", default="",
                   help="use this sim (expert: must run --clock lockstep); default: start one (expert) "
                        "or 127.0.0.1:50051 (stack)")
    p.add_argument("--cerebellum-addr", default="127.0.0.1:50052", help="stack: the running cerebellum")
    p.add_argument("--episode-timeout-s", type=float, default=600.0, help="stack: wall-clock limit per episode")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _start_sim() -> tuple[Any, str]:
    from cerebra.cli.procs import sim_process

    svc, addr, _ = sim_process(clock="lockstep")
    log_path = os.environ.get("CEREBRA_RECORD_SIM_LOG")
    svc.log = open(log_path, "a") if log_path else None   # None: no pipe, no thread copying into /dev/null
    svc.start()
    try:
        svc.wait_ready(120)
    except (RuntimeError, TimeoutError) as err:
        svc.stop()
        raise RecordError(f"cerebra-sim did not start: {err}") from None
    return svc, addr


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except RecordError as err:
        print(f"cerebra record: error: {err}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    # check the output dir before paying for the heavy imports and the sim
    if args.episodes <= 0:
        raise RecordError("--episodes must be > 0")
    out: Path = args.out.expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise RecordError(f"--out {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / "meta" / "info.json").exists():
        raise RecordError(f"--out {out} is a non-empty directory without a dataset (no meta/info.json); "
                          "choose a new or empty directory, or an existing cerebra recording to resume")
    from tqdm import tqdm

    _quiet_libraries()
    _sigterm_interrupts()
    sim_proc = None
    addr = args.sim_addr or ("127.0.0.1:50051" if args.source == "stack" else "")
    if not addr:
        sim_proc, addr = _start_sim()
    sim = SimClient(addr)
    stack = None
    ds = None
    try:
        try:
            import grpc

            grpc.channel_ready_future(sim.channel).result(timeout=10)
        except Exception:
            raise RecordError(f"cannot reach the sim at {addr}") from None
        if args.source == "stack":
            stack = StackRecorder(sim, args.cerebellum_addr)
        # the first observation tells the native frame size
        _, first = sim.reset(args.scenario, args.seed)
        size = args.image_size or (first.frame.width, first.frame.height)
        ds, sidecar = open_dataset(out, args, size)
        meta = sidecar.data
        done = sidecar.done()
        kept = len(meta["kept"])
        max_attempts = args.max_attempts or (2 * args.episodes + 10)
        tried = 0
        seed = args.seed
        bar = tqdm(total=args.episodes, initial=min(kept, args.episodes), unit="ep", desc="recording",
                   disable=args.no_progress, file=sys.stderr, dynamic_ncols=True)
        frames_total = 0
        t0 = time.monotonic()
        interrupted = False
        try:
            while kept < args.episodes and tried < max_attempts:
                if seed in done:
                    seed += 1
                    continue
                tried += 1
                if stack is not None:
                    ep = stack.run_episode(args.scenario, seed, size, args.state, args.episode_timeout_s)
                else:
                    ep = run_expert_episode(sim, args.scenario, seed, size, args.state, args.tail_frames)
                if ep.outcome == "success" and ep.frames:
                    for fr in ep.frames:
                        ds.add_frame(fr)
                    meta["pending"], meta["pending_episode"] = seed, int(ds.meta.total_episodes)
                    sidecar.save()
                    ds.save_episode()
                    meta["kept"][str(seed)] = meta.pop("pending_episode")
                    meta["pending"] = None
                    kept += 1
                    frames_total += len(ep.frames)
                    bar.update(1)
                else:
                    meta["rejected"][str(seed)] = ep.outcome or "no frames"
                sidecar.save()
                bar.set_postfix(seed=seed, last=ep.outcome, rejected=len(meta["rejected"]))
                seed += 1
        except KeyboardInterrupt:
            interrupted = True  # the dataset is finalised below; rerun the command to resume
        bar.close()
    finally:
        if ds is not None:
            ds.finalize()
        if stack is not None:
            stack.close()
        sim.close()
        if sim_proc is not None:
            sim_proc.stop()
    summary = {"out": str(out), "scenario": args.scenario, "source": args.source, "episodes": kept,
               "wanted": args.episodes, "new_frames": frames_total, "rejected": len(meta["rejected"]),
               "image_size": list(size), "fps": FPS, "wall_s": round(time.monotonic() - t0, 1),
               "interrupted": interrupted}
    print(f"kept {kept}/{args.episodes} episodes in {out} ({len(meta['rejected'])} seeds rejected)")
    print(json.dumps(summary))
    if interrupted:
        print("cerebra record: interrupted; run the same command again to continue", file=sys.stderr)
        return 130
    if kept < args.episodes:
        print(f"cerebra record: only {kept} of {args.episodes} episodes after {max_attempts} attempts",
              file=sys.stderr)
        return 1
    return 0


def _sigterm_interrupts() -> None:
    """SIGTERM (docker stop, kill) ends a recording like Ctrl-C: the dataset is finalised and resumable."""
    import signal

    def _raise(_sig: int, _frame: object) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise)


def _quiet_libraries() -> None:
    """Keep our progress bar the only one: Hugging Face datasets prints a bar per saved episode."""
    import logging

    try:
        import datasets

        datasets.disable_progress_bars()
    except ImportError:
        pass
    logging.getLogger("lerobot").setLevel(logging.WARNING)
