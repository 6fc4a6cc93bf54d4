"""`cerebra eval` for the arm: the per-episode table and its summary lines (the brain lines are the mobile eval's)."""

from __future__ import annotations

from typing import Any

from cerebra.cli.armmetrics import ArmEpisodeResult
from cerebra.cli.evalreport import brain_line, brain_warning


def _kinds(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))) or "-"


def progress_line(done: int, total: int, successes: int, r: ArmEpisodeResult) -> str:
    return (f"eval {done}/{total} success {successes} | seed {r.seed}: {r.outcome} at {r.sim_s:.2f}s, "
            f"{sum(r.interventions.values())} interventions")


def table(results: list[ArmEpisodeResult], summary: dict[str, Any]) -> str:
    head = (f"{'seed':>5} {'outcome':<10} {'time_s':>7} {'steps':>6} {'to_succ':>7} {'ws_viol':>7} "
            f"{'table':>5} {'interv':>6} {'brain':>5} {'failed':>6}")
    lines = [*brain_warning(summary), head, "-" * len(head)]
    for r in results:
        to_succ = str(r.steps_to_success) if r.steps_to_success is not None else "-"
        lines.append(f"{r.seed:>5} {r.outcome:<10} {r.sim_s:>7.2f} {r.steps:>6} {to_succ:>7} "
                     f"{r.workspace_violation_steps:>7} {r.table_contact_steps:>5} {sum(r.interventions.values()):>6} "
                     f"{r.brain_requests:>5} {sum(r.brain_failures.values()):>6}")
    lines.append("-" * len(head))
    sts = summary["steps_to_success"]
    lines.append(f"success {100 * summary['success_rate']:.1f}%  steps to success (median) "
                 f"{sts if sts is not None else '-'}  workspace violations {summary['workspace_violations']} steps  "
                 f"table contacts {summary['table_contacts']} steps")
    lines.append(f"interventions: {_kinds(summary['interventions'])}")
    lines.append(f"brain requests: {brain_line(summary)}")
    return "\n".join(lines)
