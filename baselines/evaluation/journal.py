"""The journal of a long run: every finished job saved the moment it finishes, so no result is lost.

A journal is a JSON-lines file. Its first line is the run's header: the arguments that decide what a
job's result is (the env, its keywords, the delay the laws design for, the agents), so that a resumed
run never mixes results of different settings. Every further line is one finished job, `{"key": ...,
"value": ...}`, written with one `write`, flushed and fsynced before the next job is handed out: a Ctrl-C
or a SIGKILL loses at most the jobs that were running. A line cut short by a kill is dropped when the
journal is opened again (only whole lines that parse count), so a resumed run reruns exactly that job.

JSON floats round-trip exactly (Python writes the shortest repr that reads back to the same double), so
the tables of a resumed run equal those of an uninterrupted one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


class JournalMismatchError(ValueError):
    """The journal on disk was written by a run with other settings than the one resuming it."""


class Journal:
    """Finished jobs of one run, by key (see the module docstring).

    Args:
        path: the journal file (created with its folder as needed).
        header: JSON-ready settings that decide every job's result.
        resume: keep the jobs already in `path` (its header must equal `header`); False starts afresh.
    """

    def __init__(self, path: str | Path, header: dict[str, Any], *, resume: bool) -> None:
        self.path = Path(path)
        self.header = json.loads(json.dumps(header))  # as it reads back from disk (tuples become lists)
        self.done: dict[str, Any] = {}
        if resume and self.path.is_file():
            self._load()
        self.resumed = len(self.done)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._write_all()

    def _load(self) -> None:
        lines = self.path.read_text().split("\n")
        records = []
        for line in lines[:-1]:  # the text after the last newline is a line a kill cut short
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a torn write of an older run: that job runs again
        if not records or records[0].get("header") != self.header:
            saved = records[0].get("header") if records else None
            raise JournalMismatchError(
                f"{self.path} was written with other settings ({_difference(saved, self.header)}); "
                "rerun without --resume, or with the settings it was written with"
            )
        self.done = {r["key"]: r["value"] for r in records[1:] if "key" in r}

    def _write_all(self) -> None:
        """Rewrite the file as the header and the jobs kept: atomically, through a renamed temporary file."""
        temporary = self.path.with_name(self.path.name + ".tmp")
        with temporary.open("w") as handle:
            handle.write(json.dumps({"header": self.header}) + "\n")
            for key, value in self.done.items():
                handle.write(json.dumps({"key": key, "value": value}) + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, self.path)

    def __contains__(self, key: str) -> bool:
        return key in self.done

    def __len__(self) -> int:
        return len(self.done)

    def count_saved(self) -> int:
        """The finished jobs on disk, counted from the file (after a Ctrl-C, which may land between a
        line's write and its entry in `done`, the file is the truth a resumed run reads)."""
        return sum(1 for line in self.path.read_text().split("\n")[1:-1] if _whole(line))

    def record(self, key: str, value: Any) -> None:
        """Save one finished job: one line appended, flushed and fsynced."""
        line = json.dumps({"key": key, "value": value}) + "\n"
        with self.path.open("a") as handle:
            handle.write(line)
            handle.flush()
            os.fsync(handle.fileno())
        self.done[key] = json.loads(line)["value"]


def _whole(line: str) -> bool:
    try:
        return "key" in json.loads(line)
    except json.JSONDecodeError:
        return False


def _difference(saved: dict | None, wanted: dict) -> str:
    """The header entries that differ, for the error message."""
    if saved is None:
        return "no header"
    keys = sorted(k for k in {*saved, *wanted} if saved.get(k) != wanted.get(k))
    return ", ".join(f"{k}: saved {saved.get(k)!r}, now {wanted.get(k)!r}" for k in keys)
