"""Head-only fine-tuning from the feature cache (models.engine.features): a frozen-detector variant's epochs
without the detector's forward pass.

A frozen variant's step reads the detector only through the stem outputs (the shared depth head's input),
SimOTA's assignment and the 2D loss terms; ``fit_cached`` takes them from the cache and runs the rest as
models.engine.loop.fit does: the same optimizer, schedule, EMA, L_DE on the cached assignment, per-epoch
validation (on the cached val features), dvclive curves, resume by identity and the full ``last.pt``.
``predict_cached`` turns cached eval features into the rows predict_split writes for the same checkpoint.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from models.checkpoint import CHECKPOINT_NAME
from models.decode import make_anchors
from models.device import Precision, resolve_device
from models.engine.config import TrainConfig
from models.engine.curves import write_curves
from models.engine.ema import unwrap
from models.engine.features import (CACHE_KEYS, LOSS_TERMS, MANIFEST, FeatureCacheError, cache_config,
                                    predict_identity, rows_of_batch)
from models.engine.identity import fingerprint
from models.engine.loop import LOSS_KEYS, FitOptions
from models.engine.schedule import learning_rate, set_train_mode
from models.engine.state import check_same_start, new_state, resume, save
from models.losses import depth_loss
from models.predict import PredictConfig, inference_model, memory_format_of, postprocess, with_depth


@dataclass(frozen=True)
class CachedBatch:
    stems: list[torch.Tensor]     # one [B, C, H, W] float32 per level, on the CPU
    fg: torch.Tensor              # [n_fg, 2] (image in the batch, anchor), the order of depth_raw[fg_mask]
    range_m: torch.Tensor         # [n_fg] matched range, NaN when unknown
    losses: dict[str, float]      # the batch's 2D loss terms (iou, obj, cls, l1)


class FeatureCache:
    """An opened cache folder: its manifest (and that file's hash, the cache's identity) and arrays."""

    def __init__(self, folder: str | Path):
        from pipeline.core.hashing import sha256_file

        self.folder = Path(folder)
        path = self.folder / MANIFEST
        if not path.exists():
            raise FeatureCacheError(f"{path}: no feature cache there (run features@<seed>: python -m stages.features)")
        self.manifest = json.loads(path.read_text(encoding="utf-8"))
        self.sha256 = sha256_file(path)
        missing = [f for f in self.manifest.get("files", {}) if not (self.folder / f).exists()]
        if missing:
            raise FeatureCacheError(f"{self.folder}: incomplete feature cache, missing {', '.join(missing[:3])}")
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


def depth_outputs(head: nn.Module, stems: list[torch.Tensor]) -> torch.Tensor:
    """[B, A, D]: the shared depth head on each level's stem output, anchors in YOLOXHead.forward's order."""
    return _depth_channels_first(head, stems).permute(0, 2, 1)


def _depth_channels_first(head: nn.Module, stems: list[torch.Tensor]) -> torch.Tensor:
    maps = [head.depth_pred(head.depth_convs(s)) for s in stems]
    return torch.cat([m.flatten(2) for m in maps], dim=2)


def _as_head_output(raw2d: torch.Tensor) -> torch.Tensor:
    """[B, A, 5 + C] laid out as YOLOXHead.forward returns it (a permuted [B, channels, A]): element-wise kernels
    (the sigmoids of decoding) round by layout, and the rows must be predict_split's to the bit."""
    return raw2d.transpose(1, 2).contiguous().permute(0, 2, 1)


def _to(stems: list[torch.Tensor], device: torch.device, channels_last: bool) -> list[torch.Tensor]:
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    return [s.to(device).contiguous(memory_format=fmt) for s in stems]


@torch.no_grad()
def predict_cached(model: nn.Module, folder: str | Path, cfg: PredictConfig, *, codec: Any = None) -> list[dict]:
    """The rows predict_samples gives for ``model`` (an inference model: fused, eval) on the cached frames of
    ``folder``: the cached raw 2D outputs, plus the model's depth head on the cached stems at the kept
    detections when it has one (models.predict.with_depth, as predict_samples runs it)."""
    folder = Path(folder)
    frames = json.loads((folder / "frames.json").read_text(encoding="utf-8"))
    raw_all = np.load(folder / "raw.npy", mmap_mode="r")
    stems = [np.load(p, mmap_mode="r") for p in sorted(folder.glob("stem*.npy"))]
    device = next(model.parameters()).device
    nhwc = memory_format_of(model) == torch.channels_last
    anchors = make_anchors((cfg.input_size, cfg.input_size), model.strides)
    has_depth = model.config.depth_outputs > 0
    step, n, rows = int(frames["batch"]), len(frames["keys"]), []
    for start in range(0, n, step):
        sl = slice(start, min(start + step, n))
        raw = _as_head_output(torch.from_numpy(np.array(raw_all[sl])))
        dets = postprocess(raw, anchors, model.config.num_classes, cfg)
        if has_depth:
            dets = with_depth(dets, model.head, _to([torch.from_numpy(np.array(m[sl])) for m in stems], device, nhwc))
        rows.extend(rows_of_batch(dets, {k: frames[k][sl] for k in ("keys", "ratios", "offsets", "frame_whs")}, codec))
    return rows


@dataclass(frozen=True)
class CachedValidator:
    """models.engine.validation.Validator on the cached val frames: the same rows, the same metrics."""
    folder: Path
    gt: Any
    predict: PredictConfig
    codec: Any = None

    def __call__(self, model: nn.Module) -> dict[str, float | None]:
        from models.engine.validation import VAL_METRICS
        from pipeline.metrics.evaluate import evaluate
        from pipeline.predictions import to_table

        rows = predict_cached(inference_model(unwrap(model)), self.folder, self.predict, codec=self.codec)
        summary = evaluate(to_table(rows), self.gt, has_depth=self.codec is not None,
                           file=f"{self.folder} (cached validation)")
        return {k: summary.get(k) for k in VAL_METRICS}


def cached_validator(cache: FeatureCache, shards: str | Path, curated: str | Path, cfg: TrainConfig,
                     codec: Any = None) -> CachedValidator | None:
    """Validation on the cache's val frames, with the ground truth ``make_validator`` would use."""
    if cfg.val_split is None:
        return None
    from pipeline.metrics.predicted import predicted_groundtruth

    folder, entry = cache.eval_folder("val")
    if entry["split"] != cfg.val_split:
        raise FeatureCacheError(f"{cache.folder}: cached validation frames of split {entry['split']!r}, but "
                                f"train.val_split is {cfg.val_split!r}: rerun features@<seed>")
    predict = PredictConfig(input_size=cfg.input_size, resize=cfg.resize)
    cache.check_predict(predict, entry, "validation frames")
    gt, _ = predicted_groundtruth(Path(curated), Path(shards), cfg.val_split)
    return CachedValidator(folder, gt, predict, codec)


def fit_cached(model: nn.Module, cache: FeatureCache, cfg: TrainConfig, out_dir: str | Path,
               options: FitOptions = FitOptions()) -> dict[str, Any]:
    """models.engine.loop.fit for ``trainable: depth_head`` with the detector's work read from ``cache``: the
    model (detector loaded, depth head initialised) learns its depth head in place; ``out_dir/last.pt`` after
    every epoch, the full model as fit saves it. One process (the cache holds the whole global batch)."""
    if options.world.distributed:
        raise ValueError("training from a feature cache runs in one process: launch it without torchrun")
    if cfg.trainable != "depth_head":
        raise ValueError(f"train.trainable={cfg.trainable!r}: only a frozen detector (depth_head) trains from a "
                         f"feature cache")
    ckpt_path = Path(out_dir) / CHECKPOINT_NAME
    device = resolve_device(cfg.device)
    precision = Precision(device, cfg.precision)
    iters = [cache.iters_per_epoch(e) for e in range(cfg.epochs)]
    expected = max(1, math.ceil(cache.num_samples / cfg.batch))
    if any(i != expected for i in iters):
        raise FeatureCacheError(f"{cache.folder}: {iters} cached batches per epoch, {expected} expected")
    identity = fingerprint(cfg, num_samples=cache.num_samples, w_de=options.w_de, world_size=1,
                           inputs=options.inputs)
    state = new_state(model, cfg, device, precision, identity, options.init_report)
    if options.resume:
        resume(state, ckpt_path, cfg, options.world)
    check_same_start(state, ckpt_path, options.world)
    stop = cfg.epochs if options.stop_after_epochs is None else \
        min(cfg.epochs, state.epoch + options.stop_after_epochs)
    t0, steps = time.perf_counter(), 0
    for epoch in range(state.epoch, stop):
        entry = cached_epoch(state, cache, cfg, options, epoch, expected, device)
        steps += entry["iterations"]
        if options.validate is not None and (entry["epoch"] == cfg.epochs or entry["epoch"] % cfg.val_every == 0):
            entry["val"] = options.validate(state.ema.ema)
        state.history.append(entry)
        state.epoch = epoch + 1
        save(state, ckpt_path, expected)
        if options.curves_dir is not None:
            write_curves(options.curves_dir, state.history)
    if options.progress and steps:
        print(f"trained the depth head {steps} steps from {cache.folder} in {time.perf_counter() - t0:.1f} s")
    return {
        "epochs": cfg.epochs, "epochs_done": len(state.history), "iters_per_epoch": expected,
        "images_per_epoch": cache.num_samples, "input_size": cfg.input_size, "batch": cfg.batch,
        "history": state.history, "init": dict(state.init_report or {}), "features": str(cache.folder),
    }


def cached_epoch(state, cache: FeatureCache, cfg: TrainConfig, options: FitOptions, epoch: int,
                 iters_per_epoch: int, device: torch.device) -> dict[str, Any]:
    """One epoch of depth-head steps; its history entry as train_epoch writes it (the 2D terms from the cache)."""
    model, codec = state.model, options.codec
    set_train_mode(model, cfg.trainable)
    sums, n_iter, lr = dict.fromkeys(LOSS_KEYS, 0.0), 0, None
    for i, batch in enumerate(cache.epoch_batches(epoch)):
        lr = learning_rate(epoch * iters_per_epoch + i, iters_per_epoch, cfg)
        for group in state.optimizer.param_groups:
            group["lr"] = lr
        stems = _to(batch.stems, device, cfg.channels_last)
        with state.precision.autocast():
            depth = depth_outputs(model.head, stems)
        fg = batch.fg.to(device)
        loss_de = depth_loss(depth.float()[fg[:, 0], fg[:, 1]], batch.range_m.to(device), codec)
        parts = {k: torch.tensor(v, dtype=torch.float32, device=device) for k, v in batch.losses.items()}
        total = parts["iou"] + parts["obj"] + parts["cls"] + parts["l1"] + options.w_de * loss_de
        if not torch.isfinite(total):
            raise FloatingPointError(f"non-finite loss at epoch {epoch + 1}, iteration {i + 1} (cached features "
                                     f"{cache.folder}): de {float(loss_de)}")
        state.optimizer.zero_grad(set_to_none=True)
        state.precision.backward_and_step(total, state.optimizer)
        state.ema.update(model)
        n_iter += 1
        values = {**{k: float(v) for k, v in parts.items()}, "de": float(loss_de.detach()),
                  "total": float(total.detach())}
        for k in LOSS_KEYS:
            sums[k] += values[k]
    return {"epoch": epoch + 1, "iterations": n_iter, **{k: sums[k] / max(n_iter, 1) for k in LOSS_KEYS},
            "lr": lr if n_iter else None}


def predict_detector(checkpoint: str | Path, cache: str | Path, out_dir: str | Path,
                     specs: Mapping[str, PredictConfig]) -> dict[str, int]:
    """The 2d_only ``checkpoint``'s rows (split -> PredictConfig) from the cache made from it, as
    ``<out_dir>/<split>.parquet`` (predict_split's rows: the cached raw outputs are the fused model's)."""
    from models.predict import load_for_inference
    from pipeline.predictions import to_table, write_predictions

    opened = FeatureCache(cache)
    model = load_for_inference(checkpoint, "cpu")
    counts = {}
    for split, cfg in specs.items():
        folder, entry = opened.eval_folder("predict", split)
        opened.check_predict(cfg, entry, f"split {split!r}")
        rows = predict_cached(model, folder, cfg)
        write_predictions(Path(out_dir) / f"{split}.parquet", to_table(rows))
        counts[split] = len(rows)
    return counts
