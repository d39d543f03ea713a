"""Subsampling 10 Hz -> 2 Hz: keep the frames on a fixed frame-number grid, per flight.

The grid follows frame NUMBERS, not time and not row positions: a frame is kept iff
``frame % keep_every == phase``. Why: AOT frame numbers count camera frames at 10 Hz, so the grid keeps frames
exactly ``keep_every / 10`` s apart; gaps (missing frames, rejected records, frames outside the partial set) leave
holes in the grid instead of shifting it, so one bad frame never changes which other frames are kept, and a
frame's fate does not depend on where its flight or encounter starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from pipeline.params import ParamsError, config_from_section


@dataclass(frozen=True)
class SubsampleOptions:
    """The ``subsample`` section of params.yaml (defaults = the file's; a test compares them)."""

    keep_every: int = 5
    phase: int = 0

    def __post_init__(self):
        if self.keep_every < 1 or not 0 <= self.phase < self.keep_every:
            raise ParamsError(f"subsample: keep_every must be >= 1 and 0 <= phase < keep_every "
                              f"(got {self.keep_every}, {self.phase})")


def subsample_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> SubsampleOptions:
    return config_from_section(SubsampleOptions, cfg, "subsample", file=file)


def on_grid(frame: pa.Array, keep_every: int, phase: int = 0) -> pa.Array:
    """Boolean mask of the frame numbers that lie on the grid."""
    if keep_every < 1 or not 0 <= phase < keep_every:
        raise ValueError(f"keep_every must be >= 1 and 0 <= phase < keep_every (got {keep_every}, {phase})")
    return pc.equal(pc.subtract(frame, pc.multiply(pc.divide(frame, keep_every), keep_every)), phase)


def subsample(frames: pa.Table, objects: pa.Table, *, keep_every: int, phase: int = 0) -> tuple[pa.Table, pa.Table]:
    """-> (kept frames, the objects of the kept frames); row order is preserved.

    Every object's frame is a row of ``frames`` (ingest guarantees it), so the objects are filtered by the same
    grid; the frames' ``n_objects`` prove it.
    """
    kept = frames.filter(on_grid(frames.column("frame"), keep_every, phase))
    kept_objects = objects.filter(on_grid(objects.column("frame"), keep_every, phase))
    expected = pc.sum(kept.column("n_objects")).as_py() or 0
    if expected != kept_objects.num_rows:
        raise ValueError(f"objects and frames disagree: kept frames list {expected} objects, "
                         f"{kept_objects.num_rows} objects are on kept frames")
    return kept, kept_objects
