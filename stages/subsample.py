"""DVC stage ``subsample``: keep every ``keep_every``-th frame (by frame number) -> data/curated frames + objects."""

from __future__ import annotations


from pipeline.curation.schemas import CURATED_OBJECTS, FRAMES, read_table, write_metrics, write_table
from pipeline.curation.subsample import subsample, subsample_options
from pipeline.core.params import section
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def run(args) -> None:
    p = subsample_options(section("subsample", args.params), args.params)
    frames, objects = read_table(args.frames, FRAMES), read_table(args.objects, CURATED_OBJECTS)
    # a ValueError (frames and objects disagree) is a stage error: one line, exit 2
    kept_frames, kept_objects = subsample(frames, objects, keep_every=p.keep_every, phase=p.phase)
    write_table(args.frames_out, kept_frames, FRAMES)
    write_table(args.objects_out, kept_objects, CURATED_OBJECTS)
    metrics = {"frames_in": frames.num_rows, "frames_kept": kept_frames.num_rows,
               "frames_dropped": frames.num_rows - kept_frames.num_rows,  # off the frame-number grid
               "objects_in": objects.num_rows, "objects_kept": kept_objects.num_rows,
               "objects_dropped": objects.num_rows - kept_objects.num_rows}
    write_metrics(args.metrics_out, metrics)
    print(f"subsample: {metrics['frames_kept']} of {metrics['frames_in']} frames kept")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("subsample", __doc__)
    add_paths(parser, "frames", "objects", "frames-out", "objects-out", "metrics-out")
    return run_stage("subsample", parser, run, argv)


if __name__ == "__main__":
    exit_stage(main())
