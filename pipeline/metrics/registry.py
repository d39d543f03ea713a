"""The variant registry's one 2D-only rule (params.yaml ``variants``), in a module light enough for every stage
that needs it (evaluate@, ``aotdepth evaluate``, tables) without importing the evaluation's readers."""

from __future__ import annotations

from typing import Any

from pipeline.errors import AOTFormatError


def is_2d_only(variants: dict[str, Any], name: str, *, file: str = "params.yaml") -> bool:
    """The one rule: a variant is 2D-only when its ``depth`` in the params.yaml registry is null."""
    if name not in (variants or {}):
        raise AOTFormatError(f"unknown variant {name!r} (params 'variants': {', '.join(sorted(variants or {}))})",
                             file=file)
    return (variants[name] or {}).get("depth") is None
