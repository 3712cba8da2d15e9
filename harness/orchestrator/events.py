"""The run's event log (``events.jsonl``): camera failures, dust hits, recoveries, guide
switches and reacquisitions, one JSON object a line, appended as they happen.

Assumptions and limitations: each event is written (and the file closed) when it occurs, so a
crashed run keeps every event before the crash; events are few, so the cost is immaterial.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gnc.timebase import NS_PER_S

__all__ = ["EventLog"]


class EventLog:
    """Events in memory (``records``) and in ``path``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.records: list[dict[str, Any]] = []

    def start(self) -> None:
        """An empty file for a new run."""
        self.path.write_text("")

    def add(self, t_ns: int, event: str, camera: str, **detail: Any) -> None:
        rec = {"t_s": t_ns / NS_PER_S, "event": event, "camera": camera, **detail}
        self.records.append(rec)
        with open(self.path, "a") as fh:
            fh.write(json.dumps(rec) + "\n")

    def since(self, n: int) -> list[dict[str, Any]]:
        """The events after the first ``n``."""
        return self.records[n:]

    def __len__(self) -> int:
        return len(self.records)
