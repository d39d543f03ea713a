"""DVC stage ``subsample``: keep every ``keep_every``-th frame (by frame number) -> data/curated frames + objects."""

from __future__ import annotations

import sys

from pipeline.curation.subsample import subsample, subsample_options
from pipeline.curation.tables import CURATED_OBJECTS, FRAMES, read_table, write_metrics, write_table
from pipeline.params import section

FRAMES_IN, OBJECTS_IN = "data/interim/frames.parquet", "data/interim/objects_fixed.parquet"
FRAMES_OUT, OBJECTS_OUT = "data/curated/frames.parquet", "data/curated/objects.parquet"
METRICS = "data/curated/subsample_metrics.json"


def main(params_path: str = "params.yaml") -> int:
    p = subsample_options(section("subsample", params_path), params_path)
    frames, objects = read_table(FRAMES_IN, FRAMES), read_table(OBJECTS_IN, CURATED_OBJECTS)
    kept_frames, kept_objects = subsample(frames, objects, keep_every=p.keep_every, phase=p.phase)
    write_table(FRAMES_OUT, kept_frames, FRAMES)
    write_table(OBJECTS_OUT, kept_objects, CURATED_OBJECTS)
    metrics = {"frames_in": frames.num_rows, "frames_kept": kept_frames.num_rows,
               "frames_dropped": frames.num_rows - kept_frames.num_rows,  # off the frame-number grid
               "objects_in": objects.num_rows, "objects_kept": kept_objects.num_rows,
               "objects_dropped": objects.num_rows - kept_objects.num_rows}
    write_metrics(METRICS, metrics)
    print(f"subsample: {metrics['frames_kept']} of {metrics['frames_in']} frames kept")
    return 0


if __name__ == "__main__":
    sys.exit(main())
