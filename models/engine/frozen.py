"""A frozen detector's work read from its feature cache (models.engine.feature_cache): the depth head's training
steps, validation and predictions without the detector's forward pass.

A frozen variant's step reads the detector only through the stem outputs (the shared depth head's input),
SimOTA's assignment and the 2D loss terms; ``CachedSteps`` takes them from the cache and models.engine.loop.fit
runs the rest as for any training: the same optimizer, schedule, EMA, validation (here on the cached val
features), dvclive curves, resume by identity and the full ``last.pt``. ``predict_cached`` turns cached eval
features into the rows predict_split writes for the same checkpoint.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from models.decode import make_anchors
from models.engine.distributed import World
from models.engine.ema import unwrap
from models.engine.feature_cache import CachedBatch, FeatureCache, FeatureCacheError, rows_of_batch
from models.engine.train_config import TrainConfig
from models.yolox_loss import depth_loss
from models.predict import PredictConfig, inference_model, memory_format_of, postprocess, with_depth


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


@functools.lru_cache(maxsize=4)
def _val_truth(curated: Path, shards: Path, split: str):
    """The split's ground truth, read once per process (train@<variant> validates every seed against it)."""
    from pipeline.metrics.predicted import predicted_groundtruth

    return predicted_groundtruth(curated, shards, split)[0]


def cached_validator(cache: FeatureCache, shards: str | Path, curated: str | Path, cfg: TrainConfig,
                     codec: Any = None) -> CachedValidator | None:
    """Validation on the cache's val frames, with the ground truth ``make_validator`` would use."""
    if cfg.val_split is None:
        return None
    folder, entry = cache.eval_folder("val")
    if entry["split"] != cfg.val_split:
        raise FeatureCacheError(f"{cache.folder}: cached validation frames of split {entry['split']!r}, but "
                                f"train.val_split is {cfg.val_split!r}: rerun features@<seed>")
    predict = PredictConfig(input_size=cfg.input_size, resize=cfg.resize)
    cache.check_predict(predict, entry, "validation frames")
    gt = _val_truth(Path(curated).resolve(), Path(shards).resolve(), cfg.val_split)
    return CachedValidator(folder, gt, predict, codec)


class CachedSteps:
    """A frozen-detector variant's steps from the feature cache (``trainable: depth_head``): the depth head on the
    cached stem outputs, L_DE on the cached SimOTA assignment, the cached 2D loss terms added as constants. One
    process: the cache holds the whole global batch."""

    def __init__(self, cache: FeatureCache):
        self.cache = cache
        self.name = f"cached features {cache.folder}"
        self.num_samples = cache.num_samples

    def iters_per_epoch(self, cfg: TrainConfig, world: World) -> int:
        expected = max(1, math.ceil(self.num_samples / cfg.batch))
        found = [self.cache.iters_per_epoch(e) for e in range(cfg.epochs)]
        if any(i != expected for i in found):
            raise FeatureCacheError(f"{self.cache.folder}: {found} cached batches per epoch, {expected} expected")
        return expected

    def start(self, state, cfg: TrainConfig, options) -> None:
        if options.world.distributed:
            raise ValueError("training from a feature cache runs in one process: launch it without torchrun")
        if cfg.trainable != "depth_head":
            raise ValueError(f"train.trainable={cfg.trainable!r}: only a frozen detector (depth_head) trains from a "
                             f"feature cache")
        self.cfg, self.options = cfg, options
        self.device = next(state.model.parameters()).device

    def batches(self, epoch: int, cfg: TrainConfig, world: World) -> Iterator[CachedBatch]:
        return self.cache.epoch_batches(epoch)

    def losses(self, state, batch: CachedBatch, epoch: int) -> tuple[dict[str, torch.Tensor], int]:
        device = self.device
        stems = _to(batch.stems, device, self.cfg.channels_last)
        with state.precision.autocast():
            depth = depth_outputs(state.model.head, stems)
        fg = batch.fg.to(device)
        loss_de = depth_loss(depth.float()[fg[:, 0], fg[:, 1]], batch.range_m.to(device), self.options.codec)
        parts = {k: torch.tensor(v, dtype=torch.float32, device=device) for k, v in batch.losses.items()}
        total = parts["iou"] + parts["obj"] + parts["cls"] + parts["l1"] + self.options.w_de * loss_de
        return {**parts, "de": loss_de, "total": total}, batch.stems[0].shape[0]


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
