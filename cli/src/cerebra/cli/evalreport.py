"""`cerebra eval`'s output: the progress line, the table and the summary JSON."""

from __future__ import annotations

import sys
import time
from typing import Any

from cerebra.cli import evalmetrics as em
from cerebra.cli.evalrun import EpisodeRun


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


def table(results: list[em.EpisodeResult], summary: dict[str, Any]) -> str:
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
