"""Reading params.yaml: stages and CLI commands share one loader so defaults live in one file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def load_params(path: str | Path = "params.yaml") -> dict[str, Any]:
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh) or {}


def section(name: str, path: str | Path = "params.yaml") -> dict[str, Any]:
    """One top-level section; a missing one is a clear error naming the file."""
    params = load_params(path)
    if name not in params:
        raise KeyError(f"{path}: no section {name!r}")
    return params[name]
