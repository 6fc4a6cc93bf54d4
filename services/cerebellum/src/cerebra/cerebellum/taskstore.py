"""The task state file: the recent tasks of one robot, kept across a cerebellum restart.

Written whole (temporary file, then rename) on every task start and end, never per tick; read once
at start-up, where an active task ends `interrupted` (tasks.TaskBook.restore). A missing file is an
empty history; an unreadable one is logged and set aside, never a reason not to start.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from collections.abc import Callable
from pathlib import Path

from .tasks import Task

log = logging.getLogger("cerebra.cerebellum.tasks")
VERSION = 1


class TaskStore:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()   # one writer at a time (the gRPC threads and the loop thread)

    def load(self) -> list[Task]:
        """The saved tasks, oldest first ([] when there is no file or it cannot be read)."""
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return []
        except OSError as err:
            log.warning("task state file %s unreadable (%s): starting with no task history", self.path, err)
            return []
        try:
            data = json.loads(text)
            if not isinstance(data, dict) or data.get("version") != VERSION or not isinstance(data.get("tasks"), list):
                raise ValueError("not a task state file of version 1")
            return [Task.from_dict(d) for d in data["tasks"]]
        except (ValueError, TypeError) as err:
            log.warning("task state file %s is not valid (%s): starting with no task history", self.path, err)
            return []

    def save_latest(self, tasks: Callable[[], list[Task]]) -> None:
        """`save(tasks())`, the list taken under the writer lock: the last write holds the latest tasks."""
        with self._lock:
            self.save(tasks())

    def save(self, tasks: list[Task]) -> None:
        """Write the tasks (oldest first) atomically; a failure is logged, never raised (the loop goes on)."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps({"version": VERSION, "tasks": [t.to_dict() for t in tasks]}), encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as err:
            log.warning("cannot write the task state file %s: %s", self.path, err)
