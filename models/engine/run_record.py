"""What one seed's training was made from, and what it wrote: the record that lets a later run keep it.

``train@<variant>`` trains every seed of params ``seeds`` in one process, and DVC re-runs the stage when any of its
inputs changes: a new seed, one seed's detector, a param. A seed whose ``inputs.json`` (beside its ``last.pt``)
names the same inputs as this run's -- the train config, the depth codec and w_DE, the init's and the feature
cache's or train shards' content, the curated labels, the shard manifests, the predict settings, the code the stage
runs (pipeline.core.code_deps) -- and whose outputs still hash as recorded, is kept as it is: training it again
would write the same bytes. Any difference, a missing or altered output, or no record (a run killed before it
finished) trains the seed again. The record is written last, through a temporary file and a rename.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pipeline.core.hashing import sha256_file

RECORD = "inputs.json"
FORMAT_VERSION = 1


def output_digests(folders: Mapping[str, str | Path]) -> dict[str, dict[str, str]]:
    """role -> every file below that folder (relative path -> sha256; the record itself left out), sorted: no
    absolute path enters a record."""
    out: dict[str, dict[str, str]] = {}
    for role, folder in sorted(folders.items()):
        folder = Path(folder)
        out[role] = {p.relative_to(folder).as_posix(): sha256_file(p) for p in sorted(folder.rglob("*"))
                     if p.is_file() and p.name != RECORD and not p.name.startswith(".")}
    return out


def is_current(record_dir: str | Path, inputs: Mapping[str, Any], outputs: Mapping[str, str | Path]) -> bool:
    """Whether the seed in ``record_dir`` was made from ``inputs`` and its ``outputs`` (role -> folder) hold exactly
    the files it recorded, with the same content."""
    path = Path(record_dir) / RECORD
    if not path.is_file():
        return False
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if record.get("format_version") != FORMAT_VERSION or record.get("inputs") != _plain(inputs):
        return False
    recorded = record.get("outputs") or {}
    return bool(recorded) and recorded == output_digests(outputs)


def write_record(record_dir: str | Path, inputs: Mapping[str, Any], outputs: Mapping[str, str | Path]) -> None:
    """The record of a finished seed: its inputs and the hash of every file it wrote (written last)."""
    path = Path(record_dir) / RECORD
    record = {"format_version": FORMAT_VERSION, "inputs": _plain(inputs), "outputs": output_digests(outputs)}
    tmp = path.with_name(f".{RECORD}.tmp")
    tmp.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    tmp.replace(path)


def _plain(value: Any) -> Any:
    """``value`` as JSON gives it back (tuples as lists), so that a record compares equal to the inputs it holds."""
    return json.loads(json.dumps(value, sort_keys=True))
