"""The variant registry: params.yaml ``variants:`` maps a name to its depth head, w_DE, init and train overrides.

Every rule about the registry lives here, torch-free, so that any stage (evaluate, tables, review) can ask it:
what a variant is (``load_variants``/``get_variant``), which variants are 2D only (``is_2d_only``) and which trained
with the detector frozen (``frozen_variants``). Building a variant's network and codec needs torch and lives in
``models/build.py``.

A variant's effective training settings are the ``train`` section with the variant's ``train`` overrides merged
on top, so one place (params.yaml) decides every run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.core.errors import AOTFormatError
from pipeline.core.params import load_params
from pipeline.core.profiles import deep_merge

INIT_ROOT = "results/checkpoints/2d_only/"


@dataclass(frozen=True)
class Variant:
    name: str
    depth: Mapping[str, Any] | None   # the depth codec spec; None for the 2D-only detector
    w_de: float
    init: str | None                  # checkpoint to initialise from, "{seed}" filled in by get_variant
    train: Mapping[str, Any] = field(default_factory=dict)


def load_variants(params: Mapping[str, Any], *, file: str = "params.yaml") -> dict[str, Variant]:
    table = params.get("variants")
    if not isinstance(table, Mapping) or not table:
        raise AOTFormatError("no 'variants' mapping", file=file)
    base_train = params.get("train") or {}
    out = {}
    for name, spec in table.items():
        spec = spec or {}
        if not isinstance(spec, Mapping):
            raise AOTFormatError("a variant must be a mapping", file=file, record=f"variants.{name}")
        unknown = set(spec) - {"depth", "w_de", "init", "train"}
        if unknown:
            raise AOTFormatError(f"unknown key(s) {sorted(unknown)}", file=file, record=f"variants.{name}")
        depth = spec.get("depth")
        if depth is not None and not (isinstance(depth, Mapping) and depth):
            raise AOTFormatError(f"depth must be null (2D only) or a codec spec, got {depth!r}", file=file,
                                 record=f"variants.{name}")
        init = spec.get("init") or None
        # dvc.yaml orders train@<variant> after detector@<seed> only: any other init would race its maker
        if init and not str(init).startswith(INIT_ROOT):
            raise AOTFormatError(f"init {init!r} must be null or a checkpoint under {INIT_ROOT} (e.g. "
                                 f"{INIT_ROOT}seed{{seed}}/last.pt), the detector dvc.yaml trains first",
                                 file=file, record=f"variants.{name}")
        out[str(name)] = Variant(
            name=str(name),
            depth=None if depth is None else dict(depth),   # the same rule as is_2d_only: null is 2D only
            w_de=float(spec.get("w_de") or 0.0),
            init=init,
            train=deep_merge(base_train, spec.get("train") or {}),
        )
    _check_depth_variants(params, out, file)
    return out


def _check_depth_variants(params: Mapping[str, Any], variants: Mapping[str, Variant], file: str) -> None:
    """params ``depth_variants`` (the list dvc.yaml's train matrix iterates) must name exactly the registry's
    depth variants, in its order: a variant missing there would silently never train."""
    listed = params.get("depth_variants")
    if listed is None:
        return
    expected = [name for name, v in variants.items() if v.depth is not None]
    if list(listed) != expected:
        raise AOTFormatError(f"depth_variants {list(listed)} must list the registry's depth variants in its order: "
                             f"{expected}", file=file, record="depth_variants")


def training_seeds(params: Mapping[str, Any], *, file: str = "params.yaml") -> list[int]:
    """params ``seeds``: the training seeds (dvc.yaml's seed dimension), distinct non-negative integers."""
    seeds = params.get("seeds", [0])
    if (not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds)
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise AOTFormatError(f"seeds must be a non-empty list of distinct integers >= 0, got {seeds!r}", file=file,
                             record="seeds")
    return list(seeds)


def seed_folder(parent: str | Path, seed: int) -> Path:
    """A seed's folder under a variant's: ``<parent>/seed<S>`` (checkpoints, curves, predictions, metrics)."""
    return Path(parent) / f"seed{int(seed)}"


def with_seed(variant: Variant, seed: int) -> Variant:
    """The variant as trained with ``seed``: train.seed set and "{seed}" of its init filled in."""
    init = variant.init.replace("{seed}", str(seed)) if variant.init else None
    return replace(variant, init=init, train={**variant.train, "seed": int(seed)})


def get_variant(name: str, params_path: str | Path = "params.yaml", seed: int | None = None) -> Variant:
    """One variant of the registry; with ``seed``, as trained with that seed (``with_seed``)."""
    variants = load_variants(load_params(params_path), file=str(params_path))
    if name not in variants:
        raise AOTFormatError(f"unknown variant {name!r} (known: {', '.join(variants)})", file=str(params_path))
    return variants[name] if seed is None else with_seed(variants[name], seed)


def is_2d_only(variants: dict[str, Any], name: str, *, file: str = "params.yaml") -> bool:
    """The 2D-only rule: a variant is 2D only when its ``depth`` in the params.yaml registry is null.

    ``variants`` is the raw params.yaml mapping, so that a stage needing only this rule need not validate the
    whole registry."""
    if name not in (variants or {}):
        raise AOTFormatError(f"unknown variant {name!r} (params 'variants': {', '.join(sorted(variants or {}))})",
                             file=file)
    return (variants[name] or {}).get("depth") is None


def frozen_variants(params: Mapping[str, Any]) -> frozenset[str]:
    """Variants trained with the detector frozen (``trainable: depth_head``, their own or the train section's)."""
    default = (params.get("train") or {}).get("trainable", "all")
    return frozenset(name for name, v in (params.get("variants") or {}).items()
                     if ((v or {}).get("train") or {}).get("trainable", default) == "depth_head")
