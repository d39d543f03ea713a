"""The predictions table (docs/CONTRACTS.md) as flat numpy arrays aligned with a split's ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from pipeline.aot.classes import CLASS_INDEX
from pipeline.core.errors import AOTFormatError
from pipeline.metrics.groundtruth import GroundTruth


@dataclass(frozen=True)
class Detections:
    """One row per detection in table order; ``frame`` indexes ``GroundTruth.keys``; missing depth is NaN."""

    frame: np.ndarray              # (N,) int64
    boxes: np.ndarray              # (N, 4) float64, left, top, width, height
    scores: np.ndarray             # (N,) float64
    labels: np.ndarray             # (N,) int64
    depth_m: np.ndarray            # (N,) float64, NaN when the model gives none
    depth_probs: np.ndarray | None  # (N, B) float64 for the bin models, else None

    def __len__(self) -> int:
        return len(self.scores)

    @property
    def has_depth(self) -> bool:
        return bool(np.isfinite(self.depth_m).any())

    def with_depth(self, depth_m: np.ndarray) -> Detections:
        return Detections(self.frame, self.boxes, self.scores, self.labels, np.asarray(depth_m, np.float64),
                          self.depth_probs)


def _depth_probs(column: pa.ChunkedArray, file: str) -> np.ndarray | None:
    if column.null_count == len(column):
        return None
    if column.null_count:
        raise AOTFormatError("depth_probs is null for some detections and set for others", file=file)
    flat = pa.concat_arrays([c.flatten() for c in column.chunks]) if column.num_chunks else pa.array([], pa.float64())
    n = len(column)
    width = len(flat) // n if n else 0
    lengths = np.concatenate([c.value_lengths().to_numpy(zero_copy_only=False) for c in column.chunks])
    if n and (lengths != width).any():
        row = int(np.argmax(lengths != width))
        raise AOTFormatError("depth_probs lists differ in length", file=file, record=f"row {row}")
    return np.asarray(flat.to_numpy(zero_copy_only=False), np.float64).reshape(n, width)


def detections_from_table(table: pa.Table, gt: GroundTruth, *, file: str = "<predictions>") -> Detections:
    """Aligns a validated predictions table (``pipeline.predictions.read_predictions``) with ``gt``.

    A detection on a frame outside the split is an error: it means the predictions belong to another split.
    """
    index = gt.key_index
    keys = table.column("key").to_pylist()
    frame = np.empty(len(keys), np.int64)
    for i, k in enumerate(keys):
        j = index.get(k)
        if j is None:
            raise AOTFormatError(f"key {k!r} is not a frame of split {gt.split!r}", file=file, record=f"row {i}")
        frame[i] = j
    labels = np.array([CLASS_INDEX[c] for c in table.column("class").to_pylist()], np.int64)
    boxes = np.stack([table.column(c).to_numpy(zero_copy_only=False).astype(np.float64) for c in "xywh"], axis=1)
    return Detections(
        frame=frame,
        boxes=boxes.reshape(-1, 4),
        scores=table.column("score").to_numpy(zero_copy_only=False).astype(np.float64),
        labels=labels,
        depth_m=table.column("depth_m").to_numpy(zero_copy_only=False).astype(np.float64),
        depth_probs=_depth_probs(table.column("depth_probs"), file),
    )
