"""Running many eval episodes on one stack or several, keeping what finished (the mobile base's
Evaluator and the arm's ArmEvaluator both run through here)."""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from cerebra.cli.episode import EpisodeTimeoutError


class EpisodeRunner[RunT](Protocol):
    """What run_episodes needs of an evaluator: the mobile base's Evaluator, the arm's ArmEvaluator."""

    def run_episode(self, scenario: str, seed: int) -> RunT: ...


@dataclass
class Batch:
    """What a run of episodes did besides its finished runs: the seeds left incomplete (a slow episode,
    run again once, that still ran out of wall time), the error that stopped the hand-out, a Ctrl-C."""

    incomplete: list[tuple[int, str]] = field(default_factory=list)
    error: BaseException | None = None
    interrupted: bool = False


def batch_fields(batch: Batch) -> dict[str, Any]:
    """The summary's account of what did not finish (docs/CONTRACTS.md, "Eval")."""
    out: dict[str, Any] = {"incomplete": len(batch.incomplete),
                           "incomplete_seeds": sorted(seed for seed, _ in batch.incomplete)}
    if batch.error is not None:
        out["error"] = str(batch.error)
    if batch.interrupted:
        out["interrupted"] = True
    return out


def batch_exit_code(batch: Batch) -> int:
    """0 when every episode finished; 1 when one was incomplete or an error stopped the run; 130 on Ctrl-C.
    Says on stderr what did not finish (the finished episodes are already written)."""
    for seed, why in batch.incomplete:
        print(f"cerebra eval: warning: seed {seed} incomplete: {why}", file=sys.stderr)
    if batch.error is not None:
        print(f"cerebra eval: error: {batch.error}", file=sys.stderr)
    if batch.interrupted:
        return 130
    return 1 if batch.incomplete or batch.error is not None else 0


def run_episodes[RunT](evaluators: Sequence[EpisodeRunner[RunT]], scenario: str, seeds: Sequence[int],
                 on_run: Callable[[RunT, list[RunT]], None] | None = None,
                 batch: Batch | None = None) -> list[RunT]:
    """Run one episode per seed, in seed order, on one evaluator (stack) or spread over several.

    With several, one thread per evaluator takes the next seed as it comes free. Each lockstep
    episode depends only on its scenario and seed, so the runs are the same as on one stack.
    `on_run(run, runs so far)` is called after each episode (one at a time).

    Without `batch`, the first error stops the hand-out and is raised once the running episodes end.
    With it, nothing is lost: an episode over its wall limit is run once more, then counted incomplete
    and the run goes on; another error stops the hand-out; a Ctrl-C stops it too; either is recorded in
    `batch`, and the finished runs come back (in seed order, the incomplete ones left out).
    """
    done: dict[int, RunT] = {}
    lock = threading.Lock()
    todo = iter(range(len(seeds)))
    errors: list[BaseException] = []
    stop = threading.Event()

    def one(ev: EpisodeRunner[RunT], seed: int) -> RunT | None:
        for attempt in (0, 1):
            try:
                return ev.run_episode(scenario, seed)
            except EpisodeTimeoutError as err:
                if batch is None:
                    raise
                if attempt == 1:
                    with lock:
                        batch.incomplete.append((seed, str(err)))
        return None

    def work(ev: EpisodeRunner[RunT]) -> None:
        while True:
            with lock:
                i = None if errors or stop.is_set() else next(todo, None)
            if i is None:
                return
            try:
                run = one(ev, seeds[i])
            except BaseException as err:  # re-raised in the caller's thread (or kept in the batch)
                with lock:
                    errors.append(err)
                return
            if run is None:
                continue
            with lock:
                done[i] = run
                if on_run is not None:
                    on_run(run, [done[k] for k in sorted(done)])

    try:
        if len(evaluators) == 1:
            work(evaluators[0])
        else:
            threads = [threading.Thread(target=work, args=(ev,), name=f"eval-worker-{k}", daemon=True)
                       for k, ev in enumerate(evaluators)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
    except KeyboardInterrupt:
        if batch is None:
            raise
        stop.set()
        batch.interrupted = True
    if errors:
        if batch is None or isinstance(errors[0], KeyboardInterrupt):
            if batch is not None:
                batch.interrupted = True
            else:
                raise errors[0]
        else:
            batch.error = errors[0]
    with lock:
        return [done[i] for i in sorted(done)]
