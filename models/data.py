"""Frames -> network input: letterbox, augmentation, label tensors and batches.

Augmentation keeps depth honest (PAPER.md): horizontal flip, translation and brightness/contrast change neither an
object's apparent size nor its range; there is deliberately no scale augmentation (it would require d' = d / s).
The letterbox places the resized frame at the top-left of a square canvas (pad grey 114, as YOLOX); translation
moves that paste position. ``crop`` (training only) then cuts a crop x crop window of that canvas around one of the
frame's objects, at the same scale: the detector sees small objects at their native size for a fraction of the
pixels of the whole frame, and predicts on whole frames (a fully convolutional network needs no other change). ``stretch`` (the paper: "upsample and slightly stretch" 2448 x 2048 to 2464 x 2464)
scales each axis on its own to fill the square. Every random draw comes from an RNG seeded by (seed, epoch, sample
index), never by worker or rank, so batches do not depend on how many processes prepared them; the crop's own
draws come from a second stream of the same key, so that cropping leaves the augmentation's draws as they were.
"""

from __future__ import annotations

import math
import os
import queue
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, Protocol

import cv2
import numpy as np
import torch

from pipeline.aot.classes import CLASS_INDEX

# OpenCV's own thread pool fights torch's OpenMP threads for the cores (10x slower training here): decode and
# resize single-threaded; parallelism comes from data-loader worker processes instead.
cv2.setNumThreads(0)

PAD_VALUE = 114
RESIZE_MODES = ("letterbox", "stretch")
CROP_STREAM = 1   # sample_rng stream of the crop window (stream 0: the augmentation)
MIN_BOX_PX = 1.0  # boxes cut to less than this (in input pixels) by translation are dropped


class SampleLike(Protocol):
    key: str
    image: np.ndarray
    meta: Mapping[str, Any]


@dataclass(frozen=True)
class AugmentConfig:
    hflip: float = 0.5        # probability
    translate: float = 0.1    # max shift as a fraction of the input size, each axis
    brightness: float = 0.1   # max additive change as a fraction of 255
    contrast: float = 0.2     # max multiplicative change (gain in [1 - c, 1 + c])

    @classmethod
    def from_params(cls, p: Mapping[str, Any] | None, *, file: str = "params.yaml") -> "AugmentConfig":
        from pipeline.core.params import config_from_section

        # no scale augmentation (it would change apparent distance): such a key is refused as unknown
        return config_from_section(cls, p, "train.augment", file=file)

    @property
    def enabled(self) -> bool:
        return any((self.hflip, self.translate, self.brightness, self.contrast))


@dataclass
class Letterboxed:
    image: np.ndarray          # (S, S) uint8
    labels: np.ndarray         # [n, 6] float32: class, cx, cy, w, h (input px), range_m (NaN unknown)
    ratio: tuple[float, float]  # input px per frame px (x, y): equal for letterbox
    offset: tuple[float, float]  # where the frame's top-left landed on the canvas (input px)
    frame_wh: tuple[int, int]


@dataclass
class Batch:
    images: torch.Tensor       # [B, 3, S, S] float32 0-255, grey copied to 3 channels (grey: [B, 1, S, S] uint8)
    labels: list[torch.Tensor]
    keys: list[str]
    ratios: list[tuple[float, float]]
    offsets: list[tuple[float, float]]
    frame_whs: list[tuple[int, int]]

    def pin_memory(self) -> "Batch":
        """Page-locked images (DataLoader's pin_memory calls this): the copy to the GPU can then overlap."""
        return Batch(self.images.pin_memory(), self.labels, self.keys, self.ratios, self.offsets, self.frame_whs)


def object_labels(meta: Mapping[str, Any]) -> np.ndarray:
    """[n, 6] frame-pixel labels from a sample's JSON: class index, cx, cy, w, h, range_m (NaN when null)."""
    rows = []
    for obj in meta.get("objects", []):
        r = obj.get("range_m")
        rows.append((CLASS_INDEX[obj["class"]], obj["x"] + obj["w"] / 2, obj["y"] + obj["h"] / 2, obj["w"],
                     obj["h"], np.nan if r is None else float(r)))
    return np.asarray(rows, dtype=np.float32).reshape(-1, 6)


def resize_ratios(frame_wh: tuple[int, int], size: int, resize: str) -> tuple[float, float]:
    """Input px per frame px along x and y: one ratio keeping the aspect (letterbox), or one per axis (stretch)."""
    w, h = frame_wh
    if resize == "letterbox":
        r = min(size / h, size / w)
        return r, r
    if resize == "stretch":
        return size / w, size / h
    raise ValueError(f"resize must be one of {RESIZE_MODES}, got {resize!r}")


def letterbox(image: np.ndarray, labels: np.ndarray, size: int, *, aug: AugmentConfig | None = None,
              rng: np.random.Generator | None = None, resize: str = "letterbox") -> Letterboxed:
    """Resize into a size x size canvas (keeping the aspect, or stretched), optionally augmented; labels follow."""
    h, w = image.shape[:2]
    rx, ry = resize_ratios((w, h), size, resize)
    nw, nh = (size, size) if resize == "stretch" else (max(1, round(w * rx)), max(1, round(h * ry)))
    # INTER_AREA: objects are a few pixels wide; area averaging keeps them instead of aliasing them away.
    resized = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)
    labels = labels.copy()
    labels[:, 1:5] *= np.array([rx, ry, rx, ry], dtype=np.float32)
    ox = oy = 0
    if aug is not None and aug.enabled:
        assert rng is not None, "augmentation needs an RNG"
        if rng.random() < aug.hflip:
            resized = resized[:, ::-1]
            labels[:, 1] = nw - labels[:, 1]
        if aug.translate > 0:
            t = aug.translate * size
            ox, oy = (int(round(v)) for v in rng.uniform(-t, t, size=2))
        if aug.brightness > 0 or aug.contrast > 0:
            gain = rng.uniform(1 - aug.contrast, 1 + aug.contrast)
            bias = rng.uniform(-aug.brightness, aug.brightness) * 255
            resized = np.clip(resized.astype(np.float32) * gain + bias, 0, 255).astype(np.uint8)
    canvas = np.full((size, size), PAD_VALUE, dtype=np.uint8)
    # Paste with clipping: a shift may push part of the frame off the canvas.
    x0, y0 = max(ox, 0), max(oy, 0)
    x1, y1 = min(ox + nw, size), min(oy + nh, size)
    if x1 > x0 and y1 > y0:
        canvas[y0:y1, x0:x1] = resized[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
    labels = _shift_and_clip(labels, ox, oy, (x0, y0, x1, y1))
    return Letterboxed(canvas, labels, (rx, ry), (float(ox), float(oy)), (w, h))


def _shift_and_clip(labels: np.ndarray, ox: int, oy: int, visible: tuple[int, int, int, int]) -> np.ndarray:
    if len(labels) == 0:
        return labels
    cx, cy, bw, bh = labels[:, 1] + ox, labels[:, 2] + oy, labels[:, 3], labels[:, 4]
    x1 = np.clip(cx - bw / 2, visible[0], visible[2])
    x2 = np.clip(cx + bw / 2, visible[0], visible[2])
    y1 = np.clip(cy - bh / 2, visible[1], visible[3])
    y2 = np.clip(cy + bh / 2, visible[1], visible[3])
    out = labels.copy()
    out[:, 1], out[:, 2], out[:, 3], out[:, 4] = (x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1
    return out[(out[:, 3] >= MIN_BOX_PX) & (out[:, 4] >= MIN_BOX_PX)]


def crop_window(lb: Letterboxed, crop: int, rng: np.random.Generator, small_power: float = 0.0) -> Letterboxed:
    """A ``crop`` x ``crop`` window of the canvas that holds one of its objects (the whole box when it fits, at a
    uniform position; centred on it when it is larger), or a uniform window on a frame without one. The object is
    drawn with probability proportional to ``side ** -small_power`` (side: the square root of its box area, at
    least 1 px; 0: uniformly). Labels follow the window (other objects' boxes clipped to it); the scale is
    unchanged, so are the ranges."""
    size = lb.image.shape[0]
    if not 0 < crop <= size:
        raise ValueError(f"crop must be in (0, {size}], got {crop}")
    if not small_power >= 0:
        raise ValueError(f"small_power must be >= 0, got {small_power}")
    top = size - crop
    if len(lb.labels):
        cx, cy, bw, bh = lb.labels[_window_object(lb.labels, small_power, rng), 1:5]
        x0 = _window_start(cx - bw / 2, cx + bw / 2, crop, top, rng)
        y0 = _window_start(cy - bh / 2, cy + bh / 2, crop, top, rng)
    else:
        x0, y0 = (int(v) for v in rng.integers(0, top + 1, size=2))
    labels = _shift_and_clip(lb.labels, -x0, -y0, (0, 0, crop, crop))
    offset = (lb.offset[0] - x0, lb.offset[1] - y0)
    return Letterboxed(np.ascontiguousarray(lb.image[y0:y0 + crop, x0:x0 + crop]), labels, lb.ratio, offset,
                       lb.frame_wh)


def _window_object(labels: np.ndarray, small_power: float, rng: np.random.Generator) -> int:
    """The index of the object a window is drawn around: uniform, or favouring small boxes (``crop_window``)."""
    if small_power == 0:
        return int(rng.integers(len(labels)))
    side = np.sqrt(np.maximum(labels[:, 3] * labels[:, 4], 1.0))
    weight = side ** -small_power
    return int(rng.choice(len(labels), p=weight / weight.sum()))


def _window_start(lo: float, hi: float, crop: int, top: int, rng: np.random.Generator) -> int:
    """A window start in [0, top] whose window [start, start + crop) holds [lo, hi] (uniform over those that
    do), or centres it when no window does."""
    first, last = math.ceil(hi - crop), math.floor(lo)
    first, last = max(first, 0), min(last, top)
    if first > last:   # larger than the window, or cut by the canvas edge: centre the window on it
        return int(min(max(round((lo + hi - crop) / 2), 0), top))
    return int(rng.integers(first, last + 1))


def sample_rng(seed: int, epoch: int, index: int, stream: int = 0) -> np.random.Generator:
    """The draws of one sample in one epoch; ``stream`` > 0 is an independent stream of the same sample."""
    key = [int(seed), int(epoch), int(index)]
    return np.random.default_rng(key if stream == 0 else key + [int(stream)])


def collate(items: list[Letterboxed], keys: list[str], *, grey: bool = False) -> Batch:
    """``grey``: images stay uint8 [B, 1, S, S] (the training loader: a quarter of the bytes of float, made into 3
    float channels on the device); else float [B, 3, S, S]."""
    images = torch.from_numpy(np.stack([it.image for it in items]))[:, None]
    return Batch(
        images=images if grey else images.float().expand(-1, 3, -1, -1).contiguous(),  # grey -> 3 channels
        labels=[torch.from_numpy(it.labels) for it in items],
        keys=keys,
        ratios=[it.ratio for it in items],
        offsets=[it.offset for it in items],
        frame_whs=[it.frame_wh for it in items],
    )


def prepare(sample: SampleLike, index: int, size: int, *, aug: AugmentConfig | None, seed: int, epoch: int,
            resize: str = "letterbox", file: str = "", crop: int | None = None,
            crop_small_power: float = 0.0) -> Letterboxed:
    """One sample -> network input: decoded (when it holds PNG bytes; ``file`` names where they came from in an
    error), resized, augmented by its own seeded RNG, then cut to a ``crop`` window (``crop_window``, its object
    drawn with ``crop_small_power``) if given."""
    image = sample.image
    if isinstance(image, (bytes, bytearray)):
        from pipeline.shards.reader import decode_png

        image = decode_png(image, {"key": sample.key, **sample.meta}, file=file)
    rng = sample_rng(seed, epoch, index) if aug is not None and aug.enabled else None
    boxed = letterbox(image, object_labels(sample.meta), size, aug=aug, rng=rng, resize=resize)
    if crop is None:
        return boxed
    return crop_window(boxed, crop, sample_rng(seed, epoch, index, stream=CROP_STREAM), crop_small_power)


def iter_batches(samples: Iterable[SampleLike], batch_size: int, size: int, *, aug: AugmentConfig | None = None,
                 seed: int = 0, epoch: int = 0, resize: str = "letterbox") -> Iterator[Batch]:
    """Batches in sample order; the last one may be smaller."""
    items, keys = [], []
    for i, s in enumerate(samples):
        items.append(prepare(s, i, size, aug=aug, seed=seed, epoch=epoch, resize=resize))
        keys.append(s.key)
        if len(items) == batch_size:
            yield collate(items, keys)
            items, keys = [], []
    if items:
        yield collate(items, keys)


def prefetch(iterator: Iterator[Batch], depth: int) -> Iterator[Batch]:
    """Prepares up to ``depth`` batches in a background thread (PNG decode and resize release the GIL) while the
    model trains; order is unchanged, so results do not depend on it. depth 0: no thread."""
    if depth <= 0:
        yield from iterator
        return
    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()

    def work():
        try:
            for item in iterator:
                q.put(item)
            q.put(done)
        except BaseException as exc:  # re-raised in the consumer
            q.put(exc)

    threading.Thread(target=work, daemon=True).start()
    while (item := q.get()) is not done:
        if isinstance(item, BaseException):
            raise item
        yield item


def prefetch_depth(device: torch.device) -> int:
    """How many batches ``prefetch`` should prepare ahead for a model on ``device``: 2 on a GPU (the CPU is idle
    while it computes); on the CPU 1 only where a core is left over from torch's threads. Where there is none
    (2 cores, 2 torch threads) the decode thread pre-empts a torch thread and every parallel region waits for it:
    predicting the default's val split took 21 s with the thread and 16 s without."""
    if device.type != "cpu":
        return 2
    return 1 if (os.cpu_count() or 1) > torch.get_num_threads() else 0


# A source of training samples: each epoch's order as cheap references, and how to read the sample behind one, so
# that a data-loader worker reads only the samples it prepares (models.engine.loader).
@dataclass
class SampleSource:
    order: Callable[[int], Sequence[Any]]     # epoch -> the epoch's sample references, in order
    load: Callable[[Any], SampleLike]         # reference -> sample (PNG bytes not yet decoded)
    num_samples: int
    name: str = ""                            # where the samples come from (named in errors)

    def samples_for_epoch(self, epoch: int) -> Iterator[SampleLike]:
        """Every sample of one epoch, in order (one reader)."""
        return (self.load(ref) for ref in self.order(epoch))


def shard_source(shard_dir: str, shuffle_seed: int | None) -> SampleSource:
    """The samples of one split's WebDataset shards, in the order the streaming reader gives them (shuffled per
    epoch when a seed is given); the index comes from the tar headers, once."""
    from pipeline.shards.reader import epoch_refs, index_split, read_ref

    index = index_split(shard_dir)
    n = sum(len(refs) for refs in index.values())
    return SampleSource(partial(epoch_refs, index, shuffle_seed=shuffle_seed), read_ref, n, str(shard_dir))


def _list_order(n: int, shuffle_seed: int | None, epoch: int) -> list[int]:
    if shuffle_seed is None:
        return list(range(n))
    return [int(i) for i in np.random.default_rng([int(shuffle_seed), int(epoch)]).permutation(n)]


def list_source(samples: list[SampleLike], shuffle_seed: int | None) -> SampleSource:
    """In-memory samples (tests, the built-in learning check), shuffled per epoch when a seed is given."""
    return SampleSource(partial(_list_order, len(samples), shuffle_seed), samples.__getitem__, len(samples))
