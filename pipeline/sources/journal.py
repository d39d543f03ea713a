"""The download journal: an append-only record of finished files, so a re-run skips them without hashing."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any

from pipeline.core.atomic import DiskFullError, free_bytes, is_disk_full

PART_SUFFIX = ".part"
JOURNAL_NAME = ".aotdepth-download.jsonl"


class Journal:
    """Append-only record of finished files (last line per key wins); a torn last line from a kill is ignored."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.entries: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            with open(self.path, encoding="utf-8") as fh:
                for line in fh:
                    try:
                        entry = json.loads(line)
                    except json.JSONDecodeError:
                        continue
                    if isinstance(entry, dict) and "key" in entry:
                        self.entries[entry["key"]] = entry
        self._lock = threading.Lock()
        self._fh = None

    def get(self, key: str) -> dict[str, Any] | None:
        return self.entries.get(key)

    def record(self, entry: dict[str, Any]) -> None:
        with self._lock:
            self.entries[entry["key"]] = entry
            line = json.dumps(entry, sort_keys=True) + "\n"
            try:
                if self._fh is None:
                    self.path.parent.mkdir(parents=True, exist_ok=True)
                    self._fh = open(self.path, "a", encoding="utf-8")
                self._fh.write(line)
                self._fh.flush()
            except OSError as exc:   # a torn last line is ignored when read back
                if is_disk_full(exc):
                    raise DiskFullError(self.path, len(line), free_bytes(self.path.parent)) from None
                raise

    def compact(self) -> None:
        """Rewrites one line per key, sorted (atomically), so the journal does not grow run after run."""
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None
            if not self.entries:
                return
            tmp = self.path.with_name(self.path.name + PART_SUFFIX)
            try:
                with open(tmp, "w", encoding="utf-8") as fh:
                    for key in sorted(self.entries):
                        fh.write(json.dumps(self.entries[key], sort_keys=True) + "\n")
            except OSError as exc:   # a full disk: the appended journal stays as it is, still valid
                tmp.unlink(missing_ok=True)
                if is_disk_full(exc):
                    return
                raise
            os.replace(tmp, self.path)
