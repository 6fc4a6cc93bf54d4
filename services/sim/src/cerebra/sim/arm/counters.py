"""The arm's per-episode counters, kept every control step (GroundTruth fields 21-24).

A poll of GetGroundTruth only sees the current step; these counts see every step, so a transient
excursion or touch between two polls is never missed (docs/CONTRACTS.md, "Eval: the arm").
"""

from __future__ import annotations

from dataclasses import dataclass

NOT_YET = -1.0  # task_success_time before the task first succeeded


@dataclass
class EpisodeCounters:
    steps: int = 0
    workspace_violation_steps: int = 0
    table_contact_steps: int = 0
    task_success_time: float = NOT_YET

    def count(self, sim_time: float, in_workspace: bool, touching_table: bool, success: bool) -> None:
        """One control step ended in this state."""
        self.steps += 1
        self.workspace_violation_steps += int(not in_workspace)
        self.table_contact_steps += int(touching_table)
        if success and self.task_success_time == NOT_YET:
            self.task_success_time = sim_time
