"""The frozen detector's feature cache (``features@<seed>``): what every head-only fine-tune needs, computed once.

With the detector frozen (``train.trainable: depth_head``) a depth variant's step only reads the detector's output:
each level's stem output (the depth head's input), SimOTA's assignment and the 2D loss terms, all functions of the
seeded batch and the 2d_only weights. So ``build_features`` runs the detector once over exactly the batches the
fine-tune would see (models.engine.loader, same plan and seed) and stores them; validation and prediction need the
stem outputs and the raw 2D outputs of the val/test frames, made as predict_samples makes them (fused, NHWC, the
same batches), so that a head applied to them gives predict_split's rows.

Layout of ``out`` (numpy ``.npy``: memory-mappable, byte-deterministic), every file hashed in ``manifest.json``
(written last; each file is written under a temporary name and renamed once complete):

- ``train/stem{k}.npy`` [images, C, H_k, W_k] (``train_dtype``), image rows in batch order, epoch after epoch;
- ``train/batches.npy`` int64 [batches, 5]: epoch, first image row, images, first fg row, fg rows;
- ``train/fg.npy`` int64 [fg, 2]: image row, anchor; ``train/fg_range.npy`` float32 [fg] (NaN: unknown range),
  in the order of ``depth_raw[fg_mask]``; ``train/losses.npy`` float32 [batches, 4]: iou, obj, cls, l1;
- ``eval/<split>_b<batch>/stem{k}.npy`` float32, ``raw.npy`` float32 [frames, A, 5 + C], ``frames.json`` (keys,
  letterbox ratios/offsets, frame sizes, the batch size), in the shards' manifest order.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from models.data import iter_batches, shard_source
from models.decode import make_anchors
from models.device import Precision, images_to_device, resolve_device, to_device
from models.engine.distributed import World, padded_epoch_length
from models.engine.identity import fingerprinted
from models.engine.loader import epoch_loader, epoch_plan
from models.engine.train_config import TrainConfig
from models.yolox_loss import assign_targets, detector_losses
from models.predict import (PredictConfig, Detections, captured_stems, detection_rows, inference_model,
                            memory_format_of)
from pipeline.core.atomic import atomic_path, final_path, reserve, temporary_path, write_text_atomic

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
TRAIN_DTYPES = {"fp32": np.float32, "fp16": np.float16}
# What decides the batches a fine-tune sees, and (precision, layout) the numbers the detector gives for them: the
# frozen variants must agree on these for one cache to serve them all.
CACHE_KEYS = ("input_size", "crop", "crop_small_power", "epochs", "batch", "augment", "no_aug_epochs", "resize", "seed",
              "precision", "channels_last")
LOSS_TERMS = ("iou", "obj", "cls", "l1")


class FeatureCacheError(ValueError):
    """A missing, incomplete or mismatched feature cache (the stage prints it as one line)."""


def cache_config(cfg: TrainConfig) -> dict[str, Any]:
    """The part of a train config the cache is made for (``CACHE_KEYS``)."""
    d = fingerprinted(cfg)
    return {k: d[k] for k in CACHE_KEYS}


def shared_frozen_config(configs: Mapping[str, TrainConfig]) -> TrainConfig:
    """The one train config the frozen variants (name -> config) share; a clear error naming the variants and keys
    that differ, since one cache cannot then serve them all."""
    if not configs:
        raise FeatureCacheError("no frozen variant (train.trainable: depth_head) in the registry: nothing to cache")
    names = sorted(configs)
    first = cache_config(configs[names[0]])
    for name in names[1:]:
        other = cache_config(configs[name])
        diff = [k for k in CACHE_KEYS if other[k] != first[k]]
        if diff:
            shown = "; ".join(f"{k}: {names[0]}={first[k]!r}, {name}={other[k]!r}" for k in diff)
            raise FeatureCacheError(f"the frozen variants {names[0]} and {name} train on different batches ({shown});"
                                    f" one feature cache serves only variants that agree on {', '.join(CACHE_KEYS)}")
    return configs[names[0]]


def load_detector(checkpoint: str | Path) -> torch.nn.Module:
    """The EMA weights of a 2d_only checkpoint, as a depth variant's init loads them (models.checkpoint)."""
    from models.checkpoint import load_checkpoint
    from models.network.yolox import YOLOX, NetworkConfig

    path = Path(checkpoint)
    if not path.exists():
        raise FeatureCacheError(f"{path}: no checkpoint (train the 2d_only detector of this seed first)")
    ckpt = load_checkpoint(path)
    model = YOLOX(NetworkConfig(**ckpt["network"]))
    model.load_state_dict(ckpt.get("ema") or ckpt["model"])
    return model


@dataclass(frozen=True)
class EvalSpec:
    """One cached set of eval frames: a split, predicted with ``cfg`` (its batch decides the cached batches)."""
    split: str
    cfg: PredictConfig

    @property
    def name(self) -> str:
        return f"{self.split}_b{self.cfg.batch}"


def _levels(model: torch.nn.Module, size: int) -> list[tuple[int, int, int]]:
    return [(stem.conv.out_channels, size // s, size // s) for stem, s in zip(model.head.stems, model.strides)]


def _new_array(path: Path, shape: tuple[int, ...], dtype) -> np.memmap:
    """A new ``.npy`` memory-mapped under its temporary name (:func:`_publish` renames it), its space reserved."""
    tmp = temporary_path(path)
    array = np.lib.format.open_memmap(tmp, mode="w+", dtype=dtype, shape=shape)
    try:
        reserve(tmp, tmp.stat().st_size)
    except OSError:
        del array
        tmp.unlink()
        raise
    return array


def _publish(arrays: list[np.memmap]) -> None:
    """Flushed and renamed to their final names, once completely written."""
    for array in arrays:
        array.flush()
        os.replace(array.filename, final_path(array.filename))


def _memmaps(folder: Path, n: int, levels, dtype) -> list[np.memmap]:
    folder.mkdir(parents=True, exist_ok=True)
    return [_new_array(folder / f"stem{k}.npy", (n, *shape), dtype) for k, shape in enumerate(levels)]


@torch.no_grad()
def cache_train(model: torch.nn.Module, train_shards: Path, cfg: TrainConfig, out: Path, dtype,
                progress: bool = True) -> dict[str, Any]:
    """The seeded train batches of every epoch through the frozen detector (eval mode, the fine-tune's device,
    precision and layout): stems, SimOTA assignment and 2D losses per batch."""
    device = resolve_device(cfg.device)
    precision = Precision(device, cfg.precision)
    model = to_device(model, device, cfg.channels_last).eval()
    source = shard_source(str(train_shards), cfg.seed)
    per_epoch = padded_epoch_length(source.num_samples, cfg.batch, 1)
    stems_out = _memmaps(out / "train", per_epoch * cfg.epochs, _levels(model, cfg.train_side), dtype)
    anchors = make_anchors((cfg.train_side, cfg.train_side), model.strides, device=device)
    num_classes = model.config.num_classes
    batches, fg_rows, fg_range, losses = [], [], [], []
    row = fg_start = 0
    bar = tqdm(total=per_epoch * cfg.epochs, unit="img", desc="features train", disable=not progress)
    for epoch in range(cfg.epochs):
        final_phase = epoch >= cfg.epochs - cfg.no_aug_epochs
        plan = epoch_plan(cfg, epoch)
        for batch in epoch_loader(source, plan, World(), workers=cfg.workers, pin_memory=device.type == "cuda"):
            images = images_to_device(batch.images, device, cfg.channels_last)
            with captured_stems(model) as stems, precision.autocast():
                raw = model(images)
            raw = raw.float()
            labels = [t.to(device) for t in batch.labels]
            targets = assign_targets(raw, labels, anchors, num_classes, use_l1=final_phase)
            parts = detector_losses(raw, targets, anchors, num_classes)
            n = images.shape[0]
            for k, s in enumerate(stems):
                stems_out[k][row:row + n] = s.float().cpu().numpy().astype(dtype)
            fg = targets.fg_mask.nonzero().cpu()          # row-major: the order of depth_raw[fg_mask]
            fg[:, 0] += row
            fg_rows.append(fg.numpy())
            fg_range.append(targets.range_m.float().cpu().numpy())
            losses.append([float(parts[k]) for k in LOSS_TERMS])
            batches.append([epoch, row, n, fg_start, len(fg)])
            row, fg_start = row + n, fg_start + len(fg)
            bar.update(n)
    bar.close()
    _publish(stems_out)
    _save_array(out / "train" / "batches.npy", np.asarray(batches, dtype=np.int64))
    _save_array(out / "train" / "fg.npy", np.concatenate(fg_rows).astype(np.int64).reshape(-1, 2))
    _save_array(out / "train" / "fg_range.npy", np.concatenate(fg_range).astype(np.float32))
    _save_array(out / "train" / "losses.npy", np.asarray(losses, dtype=np.float32))
    return {"images": row, "images_per_epoch": per_epoch, "num_samples": source.num_samples,
            "batches": len(batches), "fg": fg_start}


@torch.no_grad()
def cache_eval(model: torch.nn.Module, shard_dir: Path, spec: EvalSpec, out: Path, *, progress: bool = True) -> int:
    """One split through the fused inference model as predict_samples runs it (same batches, layout, device):
    stores the stems (fp32), the raw 2D outputs and the frames. Returns the frame count."""
    from pipeline.shards.manifest import read_manifest
    from pipeline.shards.reader import iter_samples

    cfg = spec.cfg
    n = int(read_manifest(shard_dir)["samples"])
    folder = out / "eval" / spec.name
    levels = _levels(model, cfg.input_size)
    stems_out = _memmaps(folder, n, levels, np.float32)
    raw_out = _new_array(folder / "raw.npy", (n, sum(h * w for _, h, w in levels), 5 + model.config.num_classes),
                         np.float32)
    device = next(model.parameters()).device
    memory_format = memory_format_of(model)
    frames: dict[str, list] = {"keys": [], "ratios": [], "offsets": [], "frame_whs": []}
    row = 0
    bar = tqdm(total=n, unit="img", desc=f"features {spec.split}", disable=not progress)
    for batch in iter_batches(iter_samples(shard_dir), cfg.batch, cfg.input_size, resize=cfg.resize):
        if row + len(batch.keys) > n:
            raise FeatureCacheError(f"{shard_dir}: the shards hold more samples than the manifest's {n}")
        with captured_stems(model) as stems:
            raw = model(batch.images.to(device, memory_format=memory_format)).float().cpu()
        b = raw.shape[0]
        for k, s in enumerate(stems):
            stems_out[k][row:row + b] = s.float().cpu().numpy()
        raw_out[row:row + b] = raw.numpy()
        frames["keys"].extend(batch.keys)
        frames["ratios"].extend(list(r) for r in batch.ratios)
        frames["offsets"].extend(list(o) for o in batch.offsets)
        frames["frame_whs"].extend(list(w) for w in batch.frame_whs)
        row += b
        bar.update(b)
    bar.close()
    if row != n:
        raise FeatureCacheError(f"{shard_dir}: the manifest lists {n} samples, the shards hold {row}")
    _publish([*stems_out, raw_out])
    _write_json(folder / "frames.json", {"batch": cfg.batch, **frames})
    return n


def rows_of_batch(dets: list[Detections], info: Mapping[str, Any], codec: Any = None) -> list[dict[str, Any]]:
    """Prediction rows of one batch's detections (info: the cached frames' keys and letterbox), as predict_samples
    makes them."""
    rows = []
    for key, det, ratio, offset, wh in zip(info["keys"], dets, info["ratios"], info["offsets"], info["frame_whs"]):
        rows.extend(detection_rows(key, det, tuple(ratio), tuple(offset), tuple(wh), codec))
    return rows


def build_features(checkpoint: str | Path, shards: str | Path, out: str | Path, cfg: TrainConfig, *,
                   val: EvalSpec | None, predict: list[EvalSpec], train_dtype: str = "fp32", variants: list[str] | None = None,
                   progress: bool = True) -> dict[str, Any]:
    """The cache of one seed's 2d_only ``checkpoint`` for fine-tunes with ``cfg`` (``shared_frozen_config``),
    into ``out`` (2d_only's own rows then come from models.engine.frozen.predict_detector). Without ``variants``
    (no frozen variant: e.g. profiles/paper.yaml trains every variant jointly) only the val/test frames are cached,
    for 2d_only's predictions. Returns the manifest (written last: a cache without one is incomplete)."""
    from pipeline.core.hashing import sha256_file, sha256_recorded

    if train_dtype not in TRAIN_DTYPES:
        raise FeatureCacheError(f"train feature dtype {train_dtype!r}: expected one of {sorted(TRAIN_DTYPES)}")
    shards, out = Path(shards), Path(out)
    detector = load_detector(checkpoint)
    if (out / MANIFEST).exists():
        (out / MANIFEST).unlink()   # an interrupted rebuild must not look complete
    train = cache_train(detector, shards / "train", cfg, out, TRAIN_DTYPES[train_dtype], progress) if variants \
        else None
    fused = inference_model(detector.to(resolve_device(cfg.device)))
    specs = {s.name: s for s in ([val] if val else []) + list(predict)}   # one copy of each split and batch
    for name in sorted(specs):
        cache_eval(fused, shards / specs[name].split, specs[name], out, progress=progress)
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != MANIFEST)
    manifest = {
        "format_version": FORMAT_VERSION,
        "checkpoint": {"path": str(checkpoint), "sha256": sha256_file(checkpoint)},
        "train": cache_config(cfg), "train_dtype": train_dtype, "variants": sorted(variants or []),
        "shards": {s: sha256_file(shards / s / "manifest.json")
                   for s in sorted({"train", *(sp.split for sp in specs.values())})},
        "train_cache": train,
        "eval": {name: s.split for name, s in sorted(specs.items())},
        "val": None if val is None else {"split": val.split, "eval": val.name, "predict": predict_identity(val.cfg)},
        "predict": {s.split: {"eval": s.name, "predict": predict_identity(s.cfg)} for s in predict},
        "files": {f: sha256_recorded(out / f) for f in files},
    }
    _write_json(out / MANIFEST, manifest)
    return manifest


@dataclass(frozen=True)
class CachedBatch:
    stems: list[torch.Tensor]     # one [B, C, H, W] float32 per level, on the CPU
    fg: torch.Tensor              # [n_fg, 2] (image in the batch, anchor), the order of depth_raw[fg_mask]
    range_m: torch.Tensor         # [n_fg] matched range, NaN when unknown
    losses: dict[str, float]      # the batch's 2D loss terms (iou, obj, cls, l1)


class FeatureCache:
    """An opened cache folder: its manifest (and that file's hash, the cache's identity) and arrays, every file
    checked against the sha256 the manifest records before any is used (each hashed once per process)."""

    def __init__(self, folder: str | Path):
        from pipeline.core.hashing import first_mismatch, sha256_file

        self.folder = Path(folder)
        path = self.folder / MANIFEST
        if not path.exists():
            raise FeatureCacheError(f"{path}: no feature cache there (run features@<seed>: python -m stages.features)")
        self.manifest = json.loads(path.read_text(encoding="utf-8"))
        self.sha256 = sha256_file(path)
        missing = [f for f in self.manifest.get("files", {}) if not (self.folder / f).exists()]
        if missing:
            raise FeatureCacheError(f"{self.folder}: incomplete feature cache, missing {', '.join(missing[:3])}")
        bad = first_mismatch({self.folder / name: sha for name, sha in sorted(self.manifest.get("files", {}).items())})
        if bad is not None:   # each file hashed once per process, before any is used
            file, expected, found = bad
            raise FeatureCacheError(f"{file}: sha256 {found}, but {path} records {expected}: the cache changed since "
                                    f"it was made (rerun features@<seed>)")
        self.has_train = self.manifest.get("train_cache") is not None   # none without a frozen variant
        train = self.folder / "train"
        empty = np.zeros((0, 5), dtype=np.int64)
        self.batches = np.load(train / "batches.npy") if self.has_train else empty
        self.fg = np.load(train / "fg.npy") if self.has_train else None
        self.fg_range = np.load(train / "fg_range.npy") if self.has_train else None
        self.losses = np.load(train / "losses.npy") if self.has_train else None
        self._stems = sorted(train.glob("stem*.npy")) if self.has_train else []

    def _require_train(self) -> None:
        if not self.has_train:
            raise FeatureCacheError(f"{self.folder}: no train batches cached (no variant trained with the detector "
                                    f"frozen when it was made): rerun features@<seed>")

    @property
    def num_samples(self) -> int:
        self._require_train()
        return int(self.manifest["train_cache"]["num_samples"])

    def check(self, cfg: TrainConfig, *, variant: str) -> None:
        """The cache must be the one this run would compute: same seed and batch-deciding settings."""
        self._require_train()
        made = self.manifest["train"]
        wanted = cache_config(cfg)
        if made["seed"] != wanted["seed"]:
            raise FeatureCacheError(f"{self.folder}: a feature cache of seed {made['seed']}, but {variant} trains "
                                    f"with seed {wanted['seed']} (use data/features/seed{wanted['seed']})")
        diff = [k for k in CACHE_KEYS if made[k] != wanted[k]]
        if diff:
            raise FeatureCacheError(f"{self.folder}: made for other train settings than {variant}'s (" + "; ".join(
                f"{k}: cache {made[k]!r}, {variant} {wanted[k]!r}" for k in diff) + "): rerun features@<seed>")

    def iters_per_epoch(self, epoch: int) -> int:
        return int((self.batches[:, 0] == epoch).sum())

    def epoch_batches(self, epoch: int) -> Iterator[CachedBatch]:
        stems = [np.load(p, mmap_mode="r") for p in self._stems]
        for j in np.flatnonzero(self.batches[:, 0] == epoch):
            _, row, n, fg0, nfg = (int(v) for v in self.batches[j])
            fg = torch.from_numpy(self.fg[fg0:fg0 + nfg].copy())
            fg[:, 0] -= row
            yield CachedBatch([torch.from_numpy(np.array(s[row:row + n], dtype=np.float32)) for s in stems], fg,
                              torch.from_numpy(self.fg_range[fg0:fg0 + nfg].copy()),
                              dict(zip(LOSS_TERMS, (float(v) for v in self.losses[j]))))

    def eval_folder(self, purpose: str, split: str | None = None) -> tuple[Path, dict[str, Any]]:
        """The cached frames of validation (``purpose`` "val") or of predicting ``split`` ("predict")."""
        entry = self.manifest["val"] if purpose == "val" else self.manifest["predict"].get(split)
        if entry is None:
            raise FeatureCacheError(f"{self.folder}: no cached {split or 'validation'} frames (made for "
                                    f"{purpose} splits {sorted(self.manifest['predict'])}); rerun features@<seed>")
        return self.folder / "eval" / entry["eval"], entry

    def check_predict(self, cfg: PredictConfig, entry: Mapping[str, Any], what: str) -> None:
        wanted = predict_identity(cfg)
        if dict(entry["predict"]) != wanted:
            diff = [k for k in wanted if entry["predict"].get(k) != wanted[k]]
            raise FeatureCacheError(f"{self.folder}: {what} cached with other predict settings ({', '.join(diff)}"
                                    f" differ): rerun features@<seed>")


def predict_identity(cfg: PredictConfig) -> dict[str, Any]:
    """A predict config without its device (fp32 everywhere: the rows do not depend on it)."""
    d = dataclasses.asdict(cfg)
    d.pop("device")
    return d


def _write_json(path: Path, data: Any) -> None:
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=True) + "\n")


def _save_array(path: Path, array: np.ndarray) -> None:
    with atomic_path(path, size=array.nbytes) as tmp:
        np.save(tmp, array)
