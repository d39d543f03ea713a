"""Training YOLOX-Tiny (and its depth variants) as YOLOX does, on CPU or GPUs, resumable per epoch.

This module runs one registry variant (``train_variant``): threads, the process group under torchrun, the model
and its init. The engine lives in ``models.engine``: ``config`` (TrainConfig), ``loop`` (fit: the epochs),
``state`` (resume and save), ``identity`` (what a checkpoint must match to be resumed), ``ema``, ``schedule`` (LR
and parameter groups), ``distributed`` and ``loader``; device, precision and timing in ``models.device`` (shared
with prediction).
"""

from __future__ import annotations

import dataclasses
import json
import random
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from models.checkpoint import init_from_checkpoint, load_coco_weights
from models.device import resolve_device, set_cpu_threads
from models.engine.config import TrainConfig
from models.engine.distributed import World, destroy_process_group, init_process_group, world_from_env
from models.engine.identity import input_fingerprint
from models.engine.loop import FitOptions, fit


def initialise(model: nn.Module, init: str | None = None, coco_weights: str | None = None, *,
               verbose: bool = True) -> dict[str, Any]:
    """Optional starting weights: official COCO YOLOX-Tiny weights, then/or one of our checkpoints."""
    report: dict[str, Any] = {}
    if coco_weights:
        report["coco"] = load_coco_weights(model, coco_weights)
    if init:
        report["checkpoint"] = init_from_checkpoint(model, init)
    for what, r in report.items():
        if verbose:
            print(f"init from {r['source']}: loaded {r['loaded']}/{r['total']} tensors; "
                  f"left at init: {len(r['left_at_init'])} ({', '.join(r['left_at_init'][:4])}"
                  f"{', ...' if len(r['left_at_init']) > 4 else ''})")
    return report


def _depth_head_loaded(report: Mapping[str, Any]) -> bool:
    return any("head.depth_pred.bias" not in r["left_at_init"] for r in report.values())


@torch.no_grad()
def init_depth_head(model: nn.Module, codec) -> None:
    """A fresh depth head's last conv: bias = the codec's start (a regression head at the prior depth, 350 m,
    instead of an encoding's zero), weights scaled by ``codec.initial_weight_gain()`` (0 for the bin heads, so
    that their first softmax is exactly uniform whatever features the trained detector feeds them)."""
    head = model.head.depth_pred
    head.bias.copy_(codec.initial_bias().expand_as(head.bias))
    head.weight.mul_(codec.initial_weight_gain())


def seeded_model(variant, seed: int, coco_weights: str | None = None, *, verbose: bool = True):
    """(codec, model, init report): the variant's network built under ``seed``, its init loaded, a fresh depth
    head started as ``init_depth_head`` says -- the same weights whichever way the run then trains."""
    from models.variants import build_codec, build_model

    torch.manual_seed(seed)
    random.seed(seed)
    codec = build_codec(variant)
    model = build_model(variant, codec)
    init_report = initialise(model, variant.init, coco_weights, verbose=verbose)
    if codec is not None and not _depth_head_loaded(init_report):
        init_depth_head(model, codec)
    return codec, model, init_report


def set_threads(world: World | None = None) -> int:
    """torch's threads: the machine's cores, shared by the ranks on it."""
    return set_cpu_threads((world or World()).local_size)


def train_config(variant, seed: int | None = None) -> TrainConfig:
    """The variant's TrainConfig; ``seed`` (the stage's ``--seed``) overrides its train.seed."""
    cfg = TrainConfig.from_params(variant.train)
    return cfg if seed is None else dataclasses.replace(cfg, seed=int(seed))


def train_variant(variant, train_shards: str | Path, out_dir: str | Path, *, coco_weights: str | None = None,
                  resume: bool = True, progress: bool = True, stop_after_epochs: int | None = None,
                  curated: str | Path | None = None, curves_dir: str | Path | None = None,
                  seed: int | None = None) -> dict[str, Any]:
    """Train one registry variant on a split's shards into ``out_dir`` (last.pt + train_summary.json).

    ``curated``: the curated labels folder; with ``train.val_split`` set, the EMA weights are scored on that
    split's shards (beside ``train_shards``) after epochs (models.engine.validation). ``curves_dir``: the dvclive
    training curves (models.engine.curves).

    Under torchrun (RANK / WORLD_SIZE set) this is one rank of a DistributedDataParallel job: the process group is
    made here and torn down at the end; only rank 0 writes.
    """
    from models.data import shard_source

    cfg = train_config(variant, seed)
    world = world_from_env()
    device = resolve_device(cfg.device, local_rank=world.local_rank)  # a bad device: one line, before any work
    set_threads(world)
    init_process_group(world, device, cfg.dist_timeout_s)
    try:
        codec, model, init_report = seeded_model(variant, cfg.seed, coco_weights, verbose=world.is_main)
        validate = None
        if curated is not None and world.is_main:
            from models.engine.validation import make_validator

            validate = make_validator(cfg.val_split, Path(train_shards).parent, curated, input_size=cfg.input_size,
                                      resize=cfg.resize, codec=codec)
        source = shard_source(str(train_shards), cfg.seed)
        options = FitOptions(codec=codec, w_de=variant.w_de,
                             inputs=input_fingerprint(variant, train_shards, coco_weights), init_report=init_report,
                             resume=resume, progress=progress, stop_after_epochs=stop_after_epochs, world=world,
                             validate=validate, curves_dir=curves_dir)
        summary = fit(model, source, cfg, out_dir, options)
        summary = {"variant": variant.name, "world_size": world.size, **summary}
        if world.is_main:
            Path(out_dir, "train_summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
        return summary
    finally:
        destroy_process_group()


def train_from_features(variant, features: str | Path, out_dir: str | Path, *, seed: int,
                        shards: str | Path, curated: str | Path | None = None,
                        curves_dir: str | Path | None = None, resume: bool = True, progress: bool = True,
                        stop_after_epochs: int | None = None) -> dict[str, Any]:
    """A frozen-detector variant's depth head trained from the feature cache of its seed (models.engine.frozen):
    init from the cache's own 2d_only checkpoint, the head seeded as ``train_variant`` seeds it; ``shards``: the
    folder of every split's shards (their manifests, the val ground truth). Writes last.pt (the full model) and
    train_summary.json."""
    from models.engine.features import FeatureCacheError
    from models.engine.frozen import FeatureCache, cached_validator, fit_cached
    from pipeline.core.hashing import sha256_file

    cfg = train_config(variant, seed)
    if cfg.trainable != "depth_head":
        raise FeatureCacheError(f"{variant.name}: train.trainable is {cfg.trainable!r}; only a frozen-detector "
                                f"variant (depth_head) trains from a feature cache (drop --features)")
    cache = FeatureCache(features)
    cache.check(cfg, variant=variant.name)
    init = cache.manifest["checkpoint"]
    if not Path(init["path"]).exists() or sha256_file(init["path"]) != init["sha256"]:
        raise FeatureCacheError(f"{cache.folder}: made from {init['path']}, which is missing or has changed since; "
                                f"rerun features@{seed}")
    resolve_device(cfg.device)
    set_threads()
    variant = dataclasses.replace(variant, init=init["path"])
    codec, model, init_report = seeded_model(variant, cfg.seed, verbose=progress)
    validate = None if curated is None else cached_validator(cache, shards, curated, cfg, codec)
    inputs = {"variant": variant.name, "depth": variant.depth, "init": init["path"], "init_sha256": init["sha256"],
              "coco_weights": None, "coco_weights_sha256": None,
              "train_manifest_sha256": cache.manifest["shards"]["train"], "features_sha256": cache.sha256}
    options = FitOptions(codec=codec, w_de=variant.w_de, inputs=inputs, init_report=init_report, resume=resume,
                         progress=progress, stop_after_epochs=stop_after_epochs, validate=validate,
                         curves_dir=curves_dir)
    summary = {"variant": variant.name, "world_size": 1, **fit_cached(model, cache, cfg, out_dir, options)}
    Path(out_dir, "train_summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary


def predict_from_features(variant, features: str | Path, checkpoint: str | Path, out_dir: str | Path,
                          cfg, splits: list[str]) -> dict[str, int]:
    """``checkpoint``'s rows for each split from the cached frames (``cfg``: the PredictConfig predict_split would
    use; the cache must have been made with it), as ``<out_dir>/<split>.parquet``. Returns the row counts."""
    from models.engine.frozen import FeatureCache, predict_cached
    from models.predict import load_for_inference
    from models.variants import build_codec
    from pipeline.predictions import to_table, write_predictions

    cache = FeatureCache(features)
    model = load_for_inference(checkpoint, cfg.device)
    codec = build_codec(variant)
    counts = {}
    for split in splits:
        folder, entry = cache.eval_folder("predict", split)
        cache.check_predict(cfg, entry, f"split {split!r}")
        rows = predict_cached(model, folder, cfg, codec=codec)
        write_predictions(Path(out_dir) / f"{split}.parquet", to_table(rows))
        counts[split] = len(rows)
    return counts
