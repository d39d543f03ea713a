"""The reference calibration: readings of the reference's bare train step (Megvii's YOLOX 0.3.0, batch 8 at 320 px),
each a fresh ``python -m bench.bench_reference --steps 8 --loop-steps 4`` process, in images/s. A wall time is
quoted only beside the median of the readings of its sitting (wall x median = "reference images").

    python -m bench.calibration --readings 3 --record results/bench/calibration.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from bench.record import ROOT, Row, add_option, median, write

COMMAND = ("-m", "bench.bench_reference", "--steps", "8", "--loop-steps", "4")


class CalibrationError(RuntimeError):
    pass


def reading(python: str = sys.executable) -> float:
    """One reading: the calibration command in a fresh process, its reference bare step from its record."""
    with tempfile.TemporaryDirectory(prefix="calibration_") as tmp:
        out = Path(tmp) / "reading.json"
        proc = subprocess.run([python, *COMMAND, "--record", str(out)], cwd=ROOT, capture_output=True, text=True)
        if proc.returncode != 0 or not out.exists():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            raise CalibrationError(f"calibration: `python {' '.join(COMMAND)}` gave no reading (exit "
                                   f"{proc.returncode}): {tail[0]}")
        readings = json.loads(out.read_text(encoding="utf-8"))["calibration"]
    if len(readings) != 1:
        raise CalibrationError(f"calibration: expected one reading from bench_reference, got {readings}")
    return readings[0]


def readings(n: int, python: str = sys.executable) -> list[float]:
    return [reading(python) for _ in range(n)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.calibration", description=__doc__.splitlines()[0])
    parser.add_argument("--readings", type=int, default=3, help="fresh bench_reference processes (default 3)")
    add_option(parser)
    args = parser.parse_args(argv)
    from bench.bench_reference import DEFAULT_ENV, missing_env

    problem = missing_env(DEFAULT_ENV)
    if problem:
        print(problem)
        return 0
    try:
        values = readings(args.readings)
    except CalibrationError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(f"calibration: the reference's bare train step {', '.join(f'{v:.2f}' for v in values)} images/s "
          f"(median {median(values):.2f})")
    row = Row(f"reference calibration, {len(values)} fresh `python {' '.join(COMMAND)}`",
              f"median {median(values):.2f} images/s ({', '.join(f'{v:.2f}' for v in values)})")
    write(args.record, "calibration", [row], argv, calibration=values)
    return 0


if __name__ == "__main__":
    sys.exit(main())
