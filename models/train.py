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
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from models.checkpoint import CHECKPOINT_NAME, init_from_checkpoint, load_coco_weights
from models.device import resolve_device, set_cpu_threads
from models.engine.distributed import World, destroy_process_group, init_process_group, world_from_env
from models.engine.identity import input_fingerprint
from models.engine.loop import FitOptions, ShardSteps, fit
from models.engine.train_config import TrainConfig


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
    from models.build import build_codec, build_model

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


def training_code() -> str:
    """The identity of the code a training runs (this module's import closure): an unfinished checkpoint resumes
    only under it."""
    from pipeline.core.code_deps import code_identity

    return code_identity(__name__)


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
    training curves (models.engine.dvclive_log).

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
        options = FitOptions(codec=codec, w_de=variant.w_de, code=training_code(),
                             inputs=input_fingerprint(variant, train_shards, coco_weights), init_report=init_report,
                             resume=resume, progress=progress, stop_after_epochs=stop_after_epochs, world=world,
                             validate=validate, curves_dir=curves_dir)
        summary = fit(model, ShardSteps(source), cfg, out_dir, options)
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
    from models.engine.feature_cache import FeatureCache, FeatureCacheError
    from models.engine.frozen import CachedSteps, cached_validator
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
                         code=training_code(),
                         progress=progress, stop_after_epochs=stop_after_epochs, validate=validate,
                         curves_dir=curves_dir)
    summary = {"variant": variant.name, "world_size": 1, **fit(model, CachedSteps(cache), cfg, out_dir, options),
               "features": str(cache.folder)}
    Path(out_dir, "train_summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary


def predict_from_features(variant, features: str | Path, checkpoint: str | Path, out_dir: str | Path,
                          cfg, splits: list[str]) -> dict[str, int]:
    """``checkpoint``'s rows for each split from the cached frames (``cfg``: the PredictConfig predict_split would
    use; the cache must have been made with it), as ``<out_dir>/<split>.parquet``. Returns the row counts."""
    from models.engine.feature_cache import FeatureCache
    from models.engine.frozen import predict_cached
    from models.predict import load_for_inference
    from models.build import build_codec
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


# What a seed's outputs are read from, beside the params: the curated labels and every split's shard manifest.
CURATED_FILES = ("frames.parquet", "objects.parquet", "splits.csv")
SHARD_SPLITS = ("train", "val", "test")


def seed_inputs(variant, seed: int, *, shards: str | Path, curated: str | Path, features: str | Path | None,
                coco_weights: str | None, predict: tuple[Any, list[str]], code_module: str) -> dict[str, Any]:
    """Everything one seed of ``variant`` is a function of (models.engine.run_record): its train config and depth
    spec, the content of its init, feature cache or COCO weights, of the curated labels and the shard manifests,
    the predict settings, and the code that ``code_module`` (the stage) runs. No path: a moved project keeps its
    records."""
    from models.engine.feature_cache import MANIFEST, predict_identity
    from models.engine.identity import fingerprinted
    from pipeline.core.code_deps import code_identity
    from pipeline.core.hashing import sha256_file

    def digest(path) -> str | None:
        return sha256_file(path) if path is not None and Path(path).is_file() else None

    cfg, splits = predict
    shards, curated = Path(shards), Path(curated)
    return {
        "variant": variant.name, "depth": variant.depth, "w_de": variant.w_de,
        "train": fingerprinted(train_config(variant, seed)),
        "init": digest(variant.init), "coco_weights": digest(coco_weights),
        "features": None if features is None else digest(Path(features) / MANIFEST),
        "curated": {name: digest(curated / name) for name in CURATED_FILES},
        "shards": {split: digest(shards / split / "manifest.json") for split in SHARD_SPLITS},
        "predict": predict_identity(cfg), "splits": list(splits),
        "code": code_identity(code_module),
    }


@dataclass(frozen=True)
class SeedFolders:
    """Where one seed of a variant reads and writes (``seed<S>/`` of each of the stage's folders)."""
    checkpoints: Path
    curves: Path
    predictions: Path | None = None   # None: no predictions written
    features: Path | None = None      # the seed's feature cache (a frozen variant trains from it)


def train_seed(variant, seed: int, folders: SeedFolders, *, params: str | Path, shards: str | Path,
               curated: str | Path, coco_weights: str | None = None, resume: bool = True,
               keep_current: str | None = None, where: str = "train") -> None:
    """One seed of ``variant``: trained (in full, or its depth head from the feature cache where it trains with the
    detector frozen), then its params ``predict.splits`` predictions. ``keep_current`` (the stage module, whose code
    the record names): a seed whose record (models.engine.run_record) shows these inputs and outputs is kept as it
    is, and a trained one gets a record.
    ``shards``: the train split's shards (the other splits beside them)."""
    from models.engine.run_record import RECORD, is_current, write_record
    from models.predict import predict_checkpoint, predict_settings

    shards = Path(shards)
    features = folders.features
    if features is not None and train_config(variant, seed).trainable != "depth_head":
        print(f"{where}: trainable is not depth_head: trains in full (the feature cache is not used)")
        features = None
    predict_cfg, splits = predict_settings(params, variant)
    outputs = {"checkpoints": folders.checkpoints, "curves": folders.curves,
               **({"predictions": folders.predictions} if folders.predictions is not None else {})}
    world = world_from_env()
    inputs = seed_inputs(variant, seed, shards=shards.parent, curated=curated, features=features,
                         coco_weights=coco_weights, predict=(predict_cfg, splits),
                         code_module=keep_current) if keep_current else None
    if keep_current and is_current(folders.checkpoints, inputs, outputs):
        if world.is_main:
            print(f"{where}: seed {seed} kept ({folders.checkpoints / RECORD}: same inputs, outputs as recorded)")
        return
    if world.is_main:
        (folders.checkpoints / RECORD).unlink(missing_ok=True)
        if folders.predictions is not None and folders.predictions.exists():
            shutil.rmtree(folders.predictions)
    if features is not None:
        summary = train_from_features(variant, features, folders.checkpoints, seed=seed, shards=shards.parent,
                                      curated=curated, curves_dir=folders.curves, resume=resume)
    else:
        summary = train_variant(variant, shards, folders.checkpoints, coco_weights=coco_weights, resume=resume,
                                curated=curated, curves_dir=folders.curves, seed=seed)
    if not world.is_main:
        return
    checkpoint = folders.checkpoints / CHECKPOINT_NAME
    if folders.predictions is not None and features is not None:
        counts = predict_from_features(variant, features, checkpoint, folders.predictions, predict_cfg, splits)
        for split, n in counts.items():
            print(f"{where}: {split}: {n} detections (cached features) -> {folders.predictions / f'{split}.parquet'}")
    elif folders.predictions is not None:
        predict_checkpoint(variant, checkpoint, shards.parent, folders.predictions, predict_cfg, splits, where)
    last = summary["history"][-1] if summary["history"] else {}
    print(f"{where}: seed {seed}: {summary['epochs_done']} epoch(s), final mean loss "
          f"{last.get('total', float('nan')):.4f} -> {checkpoint}")
    if keep_current:
        write_record(folders.checkpoints, inputs, outputs)
