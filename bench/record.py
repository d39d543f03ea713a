"""A bench's machine-readable record: its rows (what was measured, ours, the reference, the ratio, the target and
whether it is met), the command that produced them, the machine and the sitting, and the bench's raw figures.

Every bench takes ``--record FILE`` and writes one there (``make bench`` writes results/bench/<bench>.json);
``python -m bench.report`` renders docs/BENCHMARKS.md's table from them. A sitting is one ``make bench``: the
Makefile names it in ``BENCH_SITTING`` (its start), which every record of that run carries; a bench run by hand
outside it gets a sitting of its own (its start), so the report flags it as from another sitting.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RECORDS = ROOT / "results" / "bench"
SITTING_ENV = "BENCH_SITTING"
ROW_FIELDS = ("what", "ours", "reference", "ratio", "target", "met")


def utc_now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


# When the bench started: every bench imports this module as it starts.
STARTED = utc_now()
LOAD_BEFORE = os.getloadavg()[0]


@dataclass(frozen=True)
class Row:
    """One line of the table. ``met``: None where there is no target, or it does not apply to this run."""

    what: str
    ours: str
    reference: str = ""
    ratio: str = ""
    target: str = ""
    met: bool | None = None


def add_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--record", type=Path, metavar="FILE",
                        help="also write the rows as a bench record (JSON) to FILE (make bench: results/bench/)")


def command(bench: str, argv: Sequence[str] | None) -> str:
    """How the bench was run, as one would type it (its ``--record`` left out: where it wrote is not what it
    measured)."""
    args = list(sys.argv[1:] if argv is None else argv)
    kept, skip = [], False
    for a in args:
        if skip:
            skip = False
        elif a == "--record":
            skip = True
        elif not a.startswith("--record="):
            kept.append(a)
    return shlex.join(["python", "-m", f"bench.{bench}", *kept])


def machine() -> dict[str, Any]:
    """The CPU's model name and cores, torch's version and, where the bench ran torch, its threads."""
    torch = sys.modules.get("torch")    # before models.runtime, which imports it
    from models.runtime import cpu_model

    try:
        version = torch.__version__ if torch else metadata.version("torch")
    except metadata.PackageNotFoundError:
        version = None
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "torch": version,
            "torch_threads": torch.get_num_threads() if torch else None}


def write(path: Path | None, bench: str, rows: Iterable[Row], argv: Sequence[str] | None, *,
          figures: Any = None, calibration: Sequence[float] = (), extra_machine: dict[str, Any] | None = None,
          ) -> dict[str, Any] | None:
    """Writes the record to ``path`` (nothing where ``path`` is None) and returns it. ``calibration``: readings of
    the reference's bare train step (images/s) taken by this bench; ``extra_machine``: e.g. the GPU's name."""
    if path is None:
        return None
    rec = {"bench": bench, "command": command(bench, argv), "sitting": os.environ.get(SITTING_ENV) or STARTED,
           "started": STARTED, "finished": utc_now(), "machine": {**machine(), **(extra_machine or {})},
           "load": [round(LOAD_BEFORE, 2), round(os.getloadavg()[0], 2)],
           "rows": [asdict(r) for r in rows], "calibration": [round(float(c), 3) for c in calibration],
           "figures": figures}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec, indent=1, default=_plain) + "\n", encoding="utf-8")
    return rec


def _plain(value: Any) -> Any:
    """numpy scalars and the like, as JSON numbers."""
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON: {type(value).__name__}")


def median(values: Sequence[float]) -> float | None:
    return statistics.median(values) if values else None


def x(value: float) -> str:
    """A ratio as the table writes it: ``1.23x``, ``12.3x``, ``0.0042x``."""
    return f"{value:.1f}x" if value >= 10 else f"{value:.2f}x" if value >= 0.1 else f"{value:.2g}x"
