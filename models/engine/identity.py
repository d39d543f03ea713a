"""The resume identity: what a checkpoint must match to be resumed (else training starts over).

A checkpoint saves its identity (``fingerprint``, docs/CONTRACTS.md); an unfinished one resumes only when the new
run's identity is equal, key for key. The identity is the train config without the settings that only decide
where and how fast a run goes, the samples' count, the depth loss weight, the number of ranks, and the inputs by
content: the train shards' manifest, the init checkpoint and the COCO weights (``input_fingerprint``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

from models.engine.train_config import TrainConfig
from pipeline.core.hashing import sha256_file

# Settings that decide where and how fast a run goes, not what it computes: a checkpoint resumes across them
# (another device, more workers, another launcher). Precision stays in the fingerprint: it changes the numbers.
# Validation only reads the weights: it changes no update (tested), so a checkpoint resumes across it too.
NOT_FINGERPRINTED = ("device", "workers", "launcher", "dist_timeout_s", "val_split", "val_every")


def fingerprinted(cfg: TrainConfig) -> dict[str, Any]:
    """The train config's part of the identity."""
    d = asdict(cfg)
    for k in NOT_FINGERPRINTED:
        d.pop(k)
    return d


def input_fingerprint(variant, train_shards: str | Path, coco_weights: str | None) -> dict[str, Any]:
    """The inputs a checkpoint was trained from: the train shards' manifest, the init checkpoint and COCO weights
    (by content, not by name), and the depth codec's spec. Any change starts training over."""
    manifest = Path(train_shards) / "manifest.json"
    if not manifest.exists():
        raise ValueError(f"{manifest}: no manifest of the train shards (run the shard stage)")
    return {
        "variant": variant.name, "depth": variant.depth, "init": variant.init, "coco_weights": coco_weights,
        "train_manifest_sha256": sha256_file(manifest),
        "init_sha256": sha256_file(variant.init) if variant.init else None,
        "coco_weights_sha256": sha256_file(coco_weights) if coco_weights else None,
    }


def fingerprint(cfg: TrainConfig, *, num_samples: int, w_de: float, world_size: int,
                inputs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The whole identity of one training run (``inputs``: ``input_fingerprint``'s, or none)."""
    return {"train": fingerprinted(cfg), "num_samples": num_samples, "w_de": w_de, "world_size": world_size,
            **(inputs or {})}


def differences(old: Mapping[str, Any] | None, new: Mapping[str, Any]) -> list[str]:
    """The keys whose values differ between a checkpoint's identity (None: it has none) and this run's."""
    old = old or {}
    return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
