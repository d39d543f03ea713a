"""Inference over a split: letterbox, forward, decode, class-aware NMS, back to frame pixels, depth decode;
rows of the predictions table (pipeline.predictions, docs/CONTRACTS.md)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
import contextlib
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from models.data import SampleLike, iter_batches, prefetch, prefetch_depth
from models.decode import Anchors, cxcywh_to_xyxy, decode_outputs, make_anchors, to_frame_pixels
from models.nms import batched_nms
from pipeline.aot.classes import CLASSES


@dataclass(frozen=True)
class PredictConfig:
    input_size: int = 320         # train.input_size
    resize: str = "letterbox"     # train.resize: predictions are made on the input the model was trained on
    conf_threshold: float = 0.01
    nms_iou: float = 0.65
    max_detections: int = 100
    batch: int = 8
    device: str = "auto"          # auto | cpu | cuda | cuda:N (fp32: evaluation numbers do not depend on it)

    @classmethod
    def from_params(cls, predict: Mapping[str, Any] | None, train: Mapping[str, Any] | None, *,
                    file: str = "params.yaml") -> "PredictConfig":
        """params.yaml ``predict`` read strictly (``splits`` is the stage's), plus the train input settings."""
        from pipeline.core.params import check_keys, coerce, config_from_section

        section = check_keys(predict, PREDICT_KEYS, "predict", file)
        cfg = config_from_section(cls, {k: v for k, v in section.items() if k != "splits"}, "predict", file=file)
        train = dict(train or {})
        size = coerce(train.get("input_size", cls.input_size), int, "train.input_size", file)
        resize = coerce(train.get("resize", cls.resize), str, "train.resize", file)
        return dataclasses.replace(cfg, input_size=size, resize=resize)


PREDICT_KEYS = ("conf_threshold", "nms_iou", "max_detections", "batch", "device", "splits")


@dataclass
class Detections:
    """Detections of one image, boxes in input pixels (x1, y1, x2, y2)."""
    boxes: torch.Tensor
    scores: torch.Tensor
    classes: torch.Tensor
    depth_raw: torch.Tensor   # [N, D] (D = 0 without a depth head, or before ``with_depth``)
    anchors: torch.Tensor | None = None   # [N] the anchor (forward's order) each detection was decoded from


def postprocess(raw: torch.Tensor, anchors: Anchors, num_classes: int, cfg: PredictConfig) -> list[Detections]:
    """Per image: score = objectness * best class probability, threshold, class-aware NMS, top max_detections
    (the depth channels of ``raw``, if it has them, ride along)."""
    out = decode_outputs(raw, anchors, num_classes)
    result = []
    for b in range(raw.shape[0]):
        cls_prob, cls_idx = out["cls"][b].max(1)
        scores = out["obj"][b] * cls_prob
        keep = scores >= cfg.conf_threshold
        boxes = cxcywh_to_xyxy(out["boxes"][b][keep])
        scores, cls_idx, depth, index = scores[keep], cls_idx[keep], out["depth_raw"][b][keep], keep.nonzero()[:, 0]
        kept = batched_nms(boxes, scores, cls_idx, cfg.nms_iou)[: cfg.max_detections]
        result.append(Detections(boxes[kept], scores[kept], cls_idx[kept], depth[kept], index[kept]))
    return result


def with_depth(dets: list[Detections], head: torch.nn.Module, stems: list[torch.Tensor]) -> list[Detections]:
    """``dets`` of one batch with the depth head's raw outputs at their anchors (YOLOXHead.depth_at on the batch's
    stem outputs): the head runs on a few windows per frame instead of every anchor of the maps."""
    index = torch.cat([torch.stack((torch.full_like(d.anchors, b), d.anchors), 1) for b, d in enumerate(dets)])
    depth = head.depth_at(stems, index.to(stems[0].device)).float().cpu()
    parts = depth.split([len(d.anchors) for d in dets])
    return [dataclasses.replace(d, depth_raw=part) for d, part in zip(dets, parts)]


def detection_rows(key: str, det: Detections, ratio: tuple[float, float], offset: tuple[float, float],
                   frame_wh: tuple[int, int], codec: Any = None) -> list[dict[str, Any]]:
    """Rows of the predictions table for one image (frame pixels, left/top/width/height)."""
    boxes = to_frame_pixels(det.boxes, ratio, offset, frame_wh).double()
    depth_m, probs = (None, None)
    if codec is not None and len(det.scores):
        depth_m, probs = codec.decode(det.depth_raw.float())
    rows = []
    for i in range(len(det.scores)):
        x1, y1, x2, y2 = (float(v) for v in boxes[i])
        if x2 <= x1 or y2 <= y1:  # entirely outside the frame (in the letterbox padding)
            continue
        rows.append({
            "key": key, "x": x1, "y": y1, "w": x2 - x1, "h": y2 - y1,
            "score": min(max(float(det.scores[i]), 0.0), 1.0),
            "class": CLASSES[int(det.classes[i])],
            "depth_m": None if depth_m is None else float(depth_m[i]),
            "depth_probs": None if probs is None else [float(p) for p in probs[i]],
        })
    return rows


@torch.no_grad()
def predict_samples(model: torch.nn.Module, samples: Iterable[SampleLike], cfg: PredictConfig, *,
                    codec: Any = None, total: int | None = None, progress: bool = True,
                    workers: int | None = None) -> Iterator[dict[str, Any]]:
    """Prediction rows for every sample (model in eval mode; its device is used). ``workers``: batches decoded
    ahead in a background thread (None: ``models.data.prefetch_depth`` of the device); rows do not depend on it."""
    model.eval()
    device = next(model.parameters()).device
    if workers is None:
        workers = prefetch_depth(device)
    anchors = make_anchors((cfg.input_size, cfg.input_size), model.strides)  # post-processing runs on the CPU
    num_classes = model.config.num_classes
    has_depth = model.config.depth_outputs > 0
    memory_format = memory_format_of(model)
    bar = tqdm(total=total, unit="img", disable=not progress, dynamic_ncols=True, desc="predict")
    for batch in prefetch(iter_batches(samples, cfg.batch, cfg.input_size, resize=cfg.resize), workers):
        with captured_stems(model) as stems:
            raw = model(batch.images.to(device, memory_format=memory_format), with_depth=False).float().cpu()
        dets = postprocess(raw, anchors, num_classes, cfg)
        if has_depth:
            dets = with_depth(dets, model.head, stems)
        for key, det, ratio, offset, wh in zip(batch.keys, dets, batch.ratios, batch.offsets, batch.frame_whs):
            yield from detection_rows(key, det, ratio, offset, wh, codec)
        bar.update(len(batch.keys))
    bar.close()


@contextlib.contextmanager
def captured_stems(model: torch.nn.Module) -> Iterator[list[torch.Tensor | None]]:
    """The head's stem outputs of the last forward, one per level (forward hooks: the network stays as it is)."""
    stems: list[torch.Tensor | None] = [None] * len(model.head.stems)
    handles = [stem.register_forward_hook(lambda _m, _i, out, k=k: stems.__setitem__(k, out))
               for k, stem in enumerate(model.head.stems)]
    try:
        yield stems
    finally:
        for h in handles:
            h.remove()


def memory_format_of(model: torch.nn.Module) -> torch.memory_format:
    """The model's convolution layout, which its input should share (NHWC weights want NHWC images)."""
    w = next((p for p in model.parameters() if p.dim() == 4), None)
    nhwc = w is not None and not w.is_contiguous() and w.is_contiguous(memory_format=torch.channels_last)
    return torch.channels_last if nhwc else torch.contiguous_format


def load_for_inference(checkpoint: str | Path, device: str = "cpu", *, channels_last: bool = True,
                       fuse: bool = True) -> torch.nn.Module:
    """The EMA weights of a training checkpoint (made on any device: it is read onto the CPU first), in a network
    built from the checkpoint's own settings, on ``device`` (auto | cpu | cuda | cuda:N), made ready by
    ``inference_model``. ``fuse=False`` keeps the BN layers (the network as trained: parameter counts)."""
    from models.checkpoint import load_checkpoint
    from models.device import resolve_device
    from models.network.yolox import YOLOX, NetworkConfig

    device = resolve_device(device)
    ckpt = load_checkpoint(checkpoint)
    model = YOLOX(NetworkConfig(**ckpt["network"]))
    model.load_state_dict(ckpt["ema"])
    return inference_model(model.to(device), channels_last=channels_last, fuse=fuse)


def inference_model(model: torch.nn.Module, *, channels_last: bool = True, fuse: bool = True) -> torch.nn.Module:
    """``model`` in eval mode, as fast as it predicts: ``fuse``: a copy with BN folded into the convs
    (models.network.fuse); ``channels_last``: NHWC weights. Each is about 1.2x on a 2-core CPU (oneDNN, a batch of
    8 at 320 px) and helps recent GPUs too; the outputs equal the plain model's to float rounding."""
    from models.network.fuse import fuse_model

    model = fuse_model(model) if fuse else model.eval()
    return model.to(memory_format=torch.channels_last) if channels_last else model


def predict_split(model: torch.nn.Module, shard_dir: str | Path, out_path: str | Path, cfg: PredictConfig, *,
                  codec: Any = None, progress: bool = True) -> int:
    """Predict one split's shards (manifest order) into the predictions Parquet; returns the row count."""
    from pipeline.predictions import to_table, write_predictions
    from pipeline.shards.manifest import read_manifest
    from pipeline.shards.reader import iter_samples

    total = int(read_manifest(shard_dir)["samples"])
    rows = list(predict_samples(model, iter_samples(shard_dir), cfg, codec=codec, total=total,
                                progress=progress))
    write_predictions(out_path, to_table(rows))
    return len(rows)


def predict_settings(params_path: str | Path, variant) -> tuple[PredictConfig, list[str]]:
    """(PredictConfig, splits) of params ``predict`` for ``variant`` (its train input size and resize)."""
    from pipeline.core.params import load_params

    params = load_params(params_path).get("predict") or {}
    cfg = PredictConfig.from_params(params, variant.train, file=str(params_path))
    splits = params.get("splits", ["test"])
    if not isinstance(splits, list) or not all(isinstance(s, str) for s in splits):
        raise ValueError(f"{params_path}: predict.splits: expected a list of split names, got {splits!r}")
    return cfg, splits


def predict_checkpoint(variant, checkpoint: str | Path, shards: str | Path, out: str | Path, cfg: PredictConfig,
                       splits: list[str], where: str) -> dict[str, int]:
    """``checkpoint`` over ``shards/<split>`` for each split into ``out/<split>.parquet``; returns the row counts."""
    from models.build import build_codec
    from models.device import set_cpu_threads

    set_cpu_threads()
    checkpoint, shards, out = Path(checkpoint), Path(shards), Path(out)
    if not checkpoint.exists():
        raise ValueError(f"{checkpoint}: no checkpoint (train {variant.name} first)")
    model = load_for_inference(checkpoint, cfg.device)
    codec = build_codec(variant)
    counts = {}
    for split in splits:
        path = out / f"{split}.parquet"
        counts[split] = predict_split(model, shards / split, path, cfg, codec=codec)
        print(f"{where}: {split}: {counts[split]} detections -> {path}")
    return counts
