"""Profiles: a YAML of overrides deep-merged onto params.yaml (``profiles/smoke.yaml``, ``profiles/paper.yaml``).

The merged file records what was applied in its top-level ``profile`` key (the profile file's stem; several in
the order applied, joined by " + "), which REPORT.md names; ``profile: null`` is the embedded default.

``apply_profile`` edits params.yaml in place with its comments, key order and layout kept
(pipeline.core.yaml_roundtrip): a key the profile sets keeps its line and its comment, with the new value; a key
only the profile has is added at the end of its section, with the profile's own comment. A value shared through a
YAML alias (``train: *depth_finetune``) is copied before a profile changes it at one place, so that the other
places keep theirs -- what ``deep_merge`` does on plain mappings.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from pipeline.core.atomic import write_text_atomic
from pipeline.core import yaml_roundtrip


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Mappings merge key by key; anything else in ``override`` replaces the base value (lists included)."""
    out = copy.deepcopy(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _own(value: Any) -> Any:
    """``value`` itself, or a copy without its anchor where an alias may share it."""
    anchor = getattr(value, "anchor", None)
    if anchor is None or anchor.value is None:
        return value
    own = copy.deepcopy(value)
    own.yaml_set_anchor(None)
    own.anchor.value, own.anchor.always_dump = None, False
    return own


def merge_in_place(base: Any, override: Mapping[str, Any]) -> None:
    """``deep_merge`` onto a round-trip mapping, editing it: comments and order stay with the keys."""
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), Mapping):
            base[key] = _own(base[key])
            merge_in_place(base[key], value)
        else:
            base[key] = value


def apply_profile(params_path: str | Path, profile_path: str | Path, out_path: str | Path | None = None) -> dict:
    """Writes params.yaml with the profile applied (in place unless ``out_path``), comments and key order kept;
    returns the merged params as plain mappings."""
    base = yaml_roundtrip.load(params_path)
    override = yaml_roundtrip.load(profile_path) or {}
    if "profile" in override:
        raise ValueError(f"{profile_path}: a profile must not set 'profile' (apply_profile records it)")
    before = base.get("profile")
    merge_in_place(base, override)
    name = Path(profile_path).stem
    base["profile"] = f"{before} + {name}" if before else name
    text = yaml_roundtrip.dumps(base)
    write_text_atomic(out_path or params_path, text)
    return yaml.safe_load(text)


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m pipeline.core.profiles",
        description="Apply a profile (a YAML of overrides) to a params file, e.g. profiles/paper.yaml; the file keeps "
                    "its comments and key order.",
    )
    parser.add_argument("params", help="the params file to rewrite, e.g. params.yaml")
    parser.add_argument("profile", help="the overrides, e.g. profiles/paper.yaml")
    parser.add_argument("--out", default=None, help="write here instead of rewriting PARAMS")
    args = parser.parse_args(argv)
    apply_profile(args.params, args.profile, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
