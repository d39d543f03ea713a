"""Profiles: a YAML of overrides deep-merged onto params.yaml (``profiles/smoke.yaml``, ``profiles/paper.yaml``).

The merged file records what was applied in its top-level ``profile`` key (the profile file's stem; several in
the order applied, joined by " + "), which REPORT.md names; ``profile: null`` is the embedded default.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Mappings merge key by key; anything else in ``override`` replaces the base value (lists included)."""
    out = copy.deepcopy(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def apply_profile(params_path: str | Path, profile_path: str | Path, out_path: str | Path | None = None) -> dict:
    """Writes params.yaml with the profile applied (in place unless ``out_path``); returns the merged params."""
    with open(params_path, encoding="utf-8") as fh:
        base = yaml.safe_load(fh) or {}
    with open(profile_path, encoding="utf-8") as fh:
        override = yaml.safe_load(fh) or {}
    if "profile" in override:
        raise ValueError(f"{profile_path}: a profile must not set 'profile' (apply_profile records it)")
    merged = deep_merge(base, override)
    name = Path(profile_path).stem
    merged["profile"] = f"{base['profile']} + {name}" if base.get("profile") else name
    with open(out_path or params_path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(merged, fh, sort_keys=False)
    return merged


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m pipeline.core.profiles",
        description="Apply a profile (a YAML of overrides) to a params file, e.g. profiles/paper.yaml.",
    )
    parser.add_argument("params", help="the params file to rewrite, e.g. params.yaml")
    parser.add_argument("profile", help="the overrides, e.g. profiles/paper.yaml")
    parser.add_argument("--out", default=None, help="write here instead of rewriting PARAMS")
    args = parser.parse_args(argv)
    apply_profile(args.params, args.profile, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
