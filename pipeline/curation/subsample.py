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

from pipeline.core.params import ParamsError, config_from_section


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
    grid. The kept frames' ``n_objects`` are the kept objects counted per frame: a reviewer's ``drop_object``
    (pipeline/curation/decisions.py) leaves fewer objects than ingest counted, never more, and never an object
    without its frame -- both are checked, so a table that lost or gained rows elsewhere still fails here.
    """
    kept = frames.filter(on_grid(frames.column("frame"), keep_every, phase))
    kept_objects = objects.filter(on_grid(objects.column("frame"), keep_every, phase))
    return _recount(kept, kept_objects), kept_objects


def _recount(frames: pa.Table, objects: pa.Table) -> pa.Table:
    """``frames`` with ``n_objects`` = its objects' count per frame (checked against ingest's count)."""
    import polars as pl  # polars only here: the grid itself is plain Arrow

    key = ["part", "flight_id", "frame"]
    counts = pl.from_arrow(objects.select(key)).group_by(key).len("found")
    joined = (pl.from_arrow(frames.select([*key, "n_objects"])).with_row_index("_row")
              .join(counts, on=key, how="full", coalesce=True, maintain_order="left"))
    orphans = joined.filter(pl.col("_row").is_null())
    if orphans.height:
        first = orphans.row(0, named=True)
        raise ValueError(f"objects and frames disagree: {orphans['found'].sum()} object(s) on kept frames missing "
                         f"from the frames table, e.g. {first['part']}/{first['flight_id']} frame {first['frame']}")
    joined = joined.sort("_row").with_columns(pl.col("found").fill_null(0))
    more = joined.filter(pl.col("found") > pl.col("n_objects"))
    if more.height:
        first = more.row(0, named=True)
        raise ValueError(f"objects and frames disagree: {first['part']}/{first['flight_id']} frame {first['frame']} "
                         f"has {first['found']} objects, ingest counted {first['n_objects']}")
    index = frames.schema.get_field_index("n_objects")
    return frames.set_column(index, frames.schema.field(index),
                             pa.array(joined["found"].to_numpy(), frames.schema.field(index).type))
