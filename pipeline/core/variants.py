"""The variant registry: params.yaml ``variants:`` maps a name to its depth head, w_DE, init and train overrides.

Every rule about the registry lives here, torch-free, so that any stage (evaluate, tables, review) can ask it:
what a variant is (``load_variants``/``get_variant``), which variants are 2D only (``is_2d_only``) and which trained
with the detector frozen (``frozen_variants``). Building a variant's network and codec needs torch and lives in
``models/variants.py``.

A variant's effective training settings are the ``train`` section with the variant's ``train`` overrides merged
on top, so one place (params.yaml) decides every run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.core.errors import AOTFormatError
from pipeline.core.params import load_params
from pipeline.core.profiles import deep_merge


@dataclass(frozen=True)
class Variant:
    name: str
    depth: Mapping[str, Any] | None   # the depth codec spec; None for the 2D-only detector
    w_de: float
    init: str | None                  # checkpoint to initialise from (e.g. results/checkpoints/2d_only/last.pt)
    train: Mapping[str, Any] = field(default_factory=dict)
    train_dep: str | None = None      # the DVC dependency that stands for ``init`` (dvc.yaml reads it)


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
        unknown = set(spec) - {"depth", "w_de", "init", "train", "train_dep"}
        if unknown:
            raise AOTFormatError(f"unknown key(s) {sorted(unknown)}", file=file, record=f"variants.{name}")
        depth = spec.get("depth")
        if depth is not None and not (isinstance(depth, Mapping) and depth):
            raise AOTFormatError(f"depth must be null (2D only) or a codec spec, got {depth!r}", file=file,
                                 record=f"variants.{name}")
        init, train_dep = spec.get("init") or None, spec.get("train_dep")
        # DVC must know that this variant's training reads its init checkpoint, or it would run them in any order
        if init and not (train_dep and Path(init).is_relative_to(Path(train_dep))):
            raise AOTFormatError(f"init {init!r} needs train_dep set to the folder holding it (e.g. "
                                 f"{str(Path(init).parent)!r}) so that dvc.yaml orders the stages",
                                 file=file, record=f"variants.{name}")
        out[str(name)] = Variant(
            name=str(name),
            depth=None if depth is None else dict(depth),   # the same rule as is_2d_only: null is 2D only
            w_de=float(spec.get("w_de") or 0.0),
            init=init,
            train=deep_merge(base_train, spec.get("train") or {}),
            train_dep=train_dep,
        )
    return out


def get_variant(name: str, params_path: str | Path = "params.yaml") -> Variant:
    variants = load_variants(load_params(params_path), file=str(params_path))
    if name not in variants:
        raise AOTFormatError(f"unknown variant {name!r} (known: {', '.join(variants)})", file=str(params_path))
    return variants[name]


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
