"""``aotdepth synth``: write a synthetic AOT tree (the embedded default data) to a folder."""

from __future__ import annotations

import argparse
import sys

from pipeline.sources.synthetic.camera import DEFAULT_HEIGHT, DEFAULT_WIDTH, aot_pitch_fov
from pipeline.sources.synthetic.generate import DEFAULT_PARTS, DEFAULT_WORKERS, generate

HELP = "Generate a synthetic AOT tree (ground truth, valid encounters, PNG frames, manifest) deterministically."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = ("The default camera keeps AOT's pixel pitch (about 0.48 mrad/px) on a smaller frame; "
                     "--width/--height without FOVs keep that pitch. AOT's own camera: --width 2448 --height 2048 "
                     "--hfov-deg 67.8 --vfov-deg 56.8. The same arguments always give byte-identical files.")
    parser.add_argument("--out", required=True, help="output folder (created; an earlier synthetic tree is replaced)")
    parser.add_argument("--seed", type=int, required=True, help="random seed (non-negative integer)")
    parser.add_argument("--flights", type=int, required=True, help="number of flights, all parts together")
    parser.add_argument("--seconds", type=float, required=True, help="length of each flight in seconds (10 frames/s)")
    parser.add_argument("--parts", default=",".join(DEFAULT_PARTS), help="comma-separated parts, e.g. part1,part2 (default: %(default)s)")
    parser.add_argument("--labels-only", action="store_true",
                        help="write the ground truth and valid encounters only, no images (fast; for benchmarks)")
    parser.add_argument("--width", type=int, default=DEFAULT_WIDTH, help="frame width in pixels (default: %(default)s)")
    parser.add_argument("--height", type=int, default=DEFAULT_HEIGHT, help="frame height in pixels (default: %(default)s)")
    parser.add_argument("--hfov-deg", type=float, default=None,
                        help="horizontal field of view in degrees (default: AOT's pixel pitch times --width)")
    parser.add_argument("--vfov-deg", type=float, default=None,
                        help="vertical field of view in degrees (default: AOT's pixel pitch times --height)")
    parser.add_argument("--workers", type=int, default=DEFAULT_WORKERS, help="processes that build flights (default: %(default)s)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def main(args: argparse.Namespace) -> int:
    hfov, vfov = aot_pitch_fov(args.width, args.height)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    try:
        generate(args.out, seed=args.seed, parts=parts, flights=args.flights, seconds=args.seconds,
                 images=not args.labels_only, width=args.width, height=args.height,
                 hfov_deg=args.hfov_deg if args.hfov_deg is not None else hfov,
                 vfov_deg=args.vfov_deg if args.vfov_deg is not None else vfov,
                 workers=args.workers, progress=not args.no_progress)
    except (ValueError, FileExistsError) as exc:  # bad arguments or a folder we must not overwrite
        print(f"aotdepth synth: error: {exc}", file=sys.stderr)
        return 2
    return 0
