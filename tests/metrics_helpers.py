"""Small builders shared by the metrics tests: a GroundTruth and a predictions table without any file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.aot.classes import CLASS_INDEX
from pipeline.metrics.groundtruth import GroundTruth
from pipeline.predictions import to_table


def make_gt(objects: list[tuple], n_frames: int, split: str = "test") -> GroundTruth:
    """objects: (frame, class, x, y, w, h, range_m or None)."""
    keys = tuple(f"part1_{'a' * 32}_{i:06d}" for i in range(n_frames))
    return GroundTruth(
        split=split,
        keys=keys,
        width=np.full(n_frames, 640, np.int64),
        height=np.full(n_frames, 512, np.int64),
        obj_frame=np.array([o[0] for o in objects], np.int64),
        boxes=np.array([o[2:6] for o in objects], np.float64).reshape(-1, 4),
        labels=np.array([CLASS_INDEX[o[1]] for o in objects], np.int64),
        range_m=np.array([np.nan if o[6] is None else o[6] for o in objects], np.float64),
    )


def make_predictions(gt: GroundTruth, dets: list[tuple]):
    """dets: (frame, class, x, y, w, h, score, depth_m or None[, depth_probs])."""
    rows = [{"key": gt.keys[d[0]], "class": d[1], "x": d[2], "y": d[3], "w": d[4], "h": d[5], "score": d[6],
             "depth_m": d[7], "depth_probs": d[8] if len(d) > 8 else None} for d in dets]
    return to_table(rows)


def random_case(rng: np.random.Generator, n_frames: int = 30, classes=("Airplane", "Bird", "Drone")):
    """Random ground truth and noisy, partly duplicated detections with depths."""
    objects, dets = [], []
    for f in range(n_frames):
        for _ in range(rng.integers(0, 4)):
            x, y = rng.uniform(0, 500, 2)
            w, h = rng.uniform(4, 60, 2)
            c = str(rng.choice(classes))
            r = None if rng.random() < 0.3 else float(rng.uniform(10, 750))
            objects.append((f, c, x, y, w, h, r))
            for _ in range(rng.integers(0, 3)):
                jit = rng.normal(0, 0.15, 4) * [w, h, w, h]
                cc = c if rng.random() < 0.85 else str(rng.choice(classes))
                d = float(abs((r or 300.0) + rng.normal(0, 80)))
                dets.append((f, cc, x + jit[0], y + jit[1], max(w + jit[2], 1.0), max(h + jit[3], 1.0),
                             float(np.round(rng.uniform(0, 1), 3)), d))
        for _ in range(rng.integers(0, 2)):   # pure false positives
            dets.append((f, str(rng.choice(classes)), *rng.uniform(0, 500, 2), *rng.uniform(4, 40, 2),
                         float(rng.uniform(0, 1)), float(rng.uniform(0, 800))))
    return make_gt(objects, n_frames), dets


def project_runtime_rows():
    """Table 02's rows as the project's params.yaml declares them (``runtime.models``)."""
    from pipeline.core.params import project_section
    from pipeline.reporting.runtime_table import runtime_rows

    return runtime_rows(project_section("runtime"), project_section("variants"))


def runtime_jsons(rows, **common) -> dict[str, dict]:
    """One results/runtime/<name>.json per row, as the runtime stage writes it (name, variant, timings)."""
    return {r.name: {"name": r.name, "variant": r.variant, "parameters": 5_000_000, "gflops": 1.5,
                     "inference_ms": 10.0 + i, "inference_ms_spread": [9.5 + i, 10.6 + i], "postprocess_ms": 1.0,
                     "postprocess_ms_spread": [0.95, 1.1], "rounds": 9, **common} for i, r in enumerate(rows)}


def write_runtime_jsons(folder, rows, **common) -> dict[str, dict]:
    """``runtime_jsons`` written as ``<folder>/<name>.json`` (the runtime report's input); returns them."""
    records = runtime_jsons(rows, **common)
    Path(folder).mkdir(parents=True, exist_ok=True)
    for name, record in records.items():
        (Path(folder) / f"{name}.json").write_text(json.dumps(record, indent=2, sort_keys=True), encoding="utf-8")
    return records
