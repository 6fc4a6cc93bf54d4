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


def _failures_text(failures: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(failures.items(), key=lambda kv: (-kv[1], kv[0])))


def brain_line(summary: dict[str, Any]) -> str:
    requests, failures = summary.get("brain_requests", 0), summary.get("brain_failures", {})
    failed = sum(failures.values())
    if not requests:
        return "none"
    return f"{requests}, {failed} failed" + (f" ({_failures_text(failures)})" if failed else "")


def brain_warning(summary: dict[str, Any]) -> list[str]:
    """Said in words above the figures when more than half of the brain's answers failed."""
    requests, failures = summary.get("brain_requests", 0), summary.get("brain_failures", {})
    failed = sum(failures.values())
    if not requests or 2 * failed <= requests:
        return []
    return [f"THE BRAIN FAILED: {failed} of its {requests} answers were failures ({_failures_text(failures)}); "
            "the figures below show the cerebellum driving on its own (fallback, safety), not the brain.", ""]


def collision_note(summary: dict[str, Any]) -> str:
    note = f"{summary['collisions_robot_caused']} robot-caused"
    by_obstacle = summary.get("contacts_by_moving_obstacle", 0)
    if by_obstacle:
        note += f", {by_obstacle} hit while still or backing away"
    return note


def table(results: list[em.EpisodeResult], summary: dict[str, Any]) -> str:
    head = (f"{'seed':>5} {'outcome':<9} {'time_s':>7} {'path_m':>7} {'short_m':>7} {'spl':>5} {'coll':>4} "
            f"{'brain%':>6} {'done':>6}")
    lines = [*brain_warning(summary), head, "-" * len(head)]
    for r in results:
        brain_share = 100.0 * r.sources.get("brain", 0) / r.ticks if r.ticks else 0.0
        t = f"{r.time_to_goal_s:.1f}" if r.time_to_goal_s is not None else f"({r.sim_s:.1f})"
        lines.append(f"{r.seed:>5} {r.outcome:<9} {t:>7} {r.path_length_m:>7.2f} {r.shortest_path_m:>7.2f} "
                     f"{r.spl:>5.2f} {r.collisions:>4} {brain_share:>6.1f} {done_mark(r):>6}")
    lines.append("-" * len(head))
    share = ", ".join(f"{k} {100 * v:.1f}%" for k, v in summary["decision_share"].items())
    mtg = summary["mean_time_to_goal_s"]
    lines.append(f"success {100 * summary['success_rate']:.1f}%  SPL {summary['spl']:.3f}  "
                 f"collisions {summary['collisions']} ({collision_note(summary)})  "
                 f"time to goal {mtg if mtg is not None else '-'} s")
    lat50, lat95 = summary["brain_latency_ms_p50"], summary["brain_latency_ms_p95"]
    lines.append(f"decisions: {share or '-'}  brain latency p50 {lat50} ms p95 {lat95} ms")
    lines.append(f"brain requests: {brain_line(summary)}")
    lines.append(done_line(summary, len(results)))
    return "\n".join(lines)


def done_mark(r: em.EpisodeResult) -> str:
    """The brain's done beside the ground truth: yes / no, FALSE (said done, did not arrive), MISSED."""
    if r.brain_done:
        return "yes" if r.success else "FALSE"
    return "MISSED" if r.success else "no"


def done_line(summary: dict[str, Any], n: int) -> str:
    d = summary.get("done") or {}
    if not n:
        return "brain's done: -"

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.1f}%"

    line = (f"brain's done: agrees with the ground truth on {d.get('agree', 0)}/{n}, precision {pct(d.get('precision'))}"
            f" recall {pct(d.get('recall'))} (said {d.get('said', 0)}, {d.get('false', 0)} false, "
            f"{d.get('missed', 0)} missed)")
    if d.get("false"):
        line += f"  WARNING: the brain said done {d['false']} times before arriving"
    return line
