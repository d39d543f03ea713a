"""Split: a partition of the flights, 60/20/20 within one flight, seeded, balanced, pinned; the stages are
byte-identical when run twice."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.curation.split import SPLITS, assign_splits, split_sizes
from pipeline.curation.splits_file import write_splits_csv
from pipeline.curation.schemas import CURATED_OBJECTS, FRAMES
from pipeline.core.errors import AOTFormatError

REPO = Path(__file__).resolve().parents[1]


def tables(n_flights: int, seed: int = 0):
    frames, objects = [], []
    for i in range(n_flights):
        part, fid = f"part{1 + i % 2}", f"{i:032x}"
        frames.append(dict(part=part, flight_id=fid, frame=0, time_ns=10**18, img_name="", width=8, height=8,
                           n_objects=2))
        for j, cls in enumerate(("Bird", "Helicopter") if (i * 7 + seed) % 3 else ("Airplane", "Drone")):
            objects.append(dict(part=part, flight_id=fid, frame=0, time_ns=10**18, object_id=f"{cls}{j}",
                                **{"class": cls}, x=1.0, y=1.0, w=1.0, h=1.0, range_m=float((i * 97) % 900),
                                planned=True, is_above_horizon=0, range_m_raw=None))
    return pa.Table.from_pylist(frames, schema=FRAMES), pa.Table.from_pylist(objects, schema=CURATED_OBJECTS)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 80), st.integers(0, 1000), st.sampled_from(["random", "balanced"]))
def test_partition_of_the_flights_within_one_flight_of_60_20_20(n, seed, strategy):
    frames, objects = tables(n)
    assignment, report = assign_splits(frames, objects, strategy=strategy, seed=seed, candidates=5)
    flights = set(zip(frames.column("part").to_pylist(), frames.column("flight_id").to_pylist()))
    assert set(assignment) == flights and set(assignment.values()) <= set(SPLITS)
    assert len(flights) == n  # these tables have no flight id in two parts: ids and (part, id) coincide
    for split, frac in zip(SPLITS, (0.6, 0.2, 0.2)):
        count = sum(1 for s in assignment.values() if s == split)
        assert abs(count - frac * n) < 1 and report["flights"][split] == count


def test_sizes_sum_and_stay_close():
    for n in range(0, 200):
        sizes = split_sizes(n, (0.6, 0.2, 0.2))
        assert sum(sizes) == n and all(abs(s - f * n) < 1 for s, f in zip(sizes, (0.6, 0.2, 0.2)))


def test_seeded_and_balanced_beats_random():
    frames, objects = tables(30)
    a1, r1 = assign_splits(frames, objects, strategy="random", seed=3)
    a2, _ = assign_splits(frames, objects, strategy="random", seed=3)
    a3, _ = assign_splits(frames, objects, strategy="random", seed=4)
    assert a1 == a2 and a1 != a3
    b, rb = assign_splits(frames, objects, strategy="balanced", seed=3, candidates=50)
    assert rb["divergence"]["total"] <= r1["divergence"]["total"]
    assert set(rb["divergence"]) == {"class", "depth", "total"} and 0 <= rb["chosen_candidate"] < 50


def test_pinned_file_is_reused_and_checked(tmp_path: Path):
    frames, objects = tables(10)
    given_, _ = assign_splits(frames, objects, strategy="random", seed=1)
    pinned = tmp_path / "pinned.csv"
    write_splits_csv(pinned, {**given_, ("part9", "f" * 32): "test"})
    got, report = assign_splits(frames, objects, strategy="random", seed=99, pinned=pinned)
    assert got == given_ and report["strategy"] == "pinned" and report["pinned_rows_unused"] == 1
    lines = pinned.read_text().splitlines()
    assert lines[0] == "part,flight_id,split" and lines[1:] == sorted(lines[1:])
    pinned.write_text("\n".join(lines[:3]) + "\n")
    with pytest.raises(AOTFormatError, match="not pinned"):
        assign_splits(frames, objects, pinned=pinned)
    pinned.write_text("part,flight_id,split\npart1,x,holdout\n")
    with pytest.raises(AOTFormatError, match="holdout"):
        assign_splits(frames, objects, pinned=pinned)


def cross_part_tables(n_flights: int, shared_every: int = 2):
    """``n_flights`` flight ids in part1/part2; every ``shared_every``-th is also recorded in part3 (camera 1)."""
    frames, objects = (t.to_pylist() for t in tables(n_flights))
    for f in list(frames):
        if int(f["flight_id"], 16) % shared_every == 0:
            frames.append({**f, "part": "part3"})
    for o in list(objects):
        if int(o["flight_id"], 16) % shared_every == 0:
            objects.append({**o, "part": "part3"})
    return pa.Table.from_pylist(frames, schema=FRAMES), pa.Table.from_pylist(objects, schema=CURATED_OBJECTS)


@pytest.mark.parametrize("strategy", ["random", "balanced"])
def test_a_flight_in_two_parts_never_lands_in_two_splits(strategy):
    frames, objects = cross_part_tables(20)
    for seed in range(10):
        assignment, report = assign_splits(frames, objects, strategy=strategy, seed=seed, candidates=5)
        by_id: dict[str, set[str]] = {}
        for (_, fid), split in assignment.items():
            by_id.setdefault(fid, set()).add(split)
        assert all(len(s) == 1 for s in by_id.values())
        # the fractions count flight ids (20), not (part, flight_id) rows (30)
        assert report["flights"] == {"train": 12, "val": 4, "test": 4}
        assert sum(report["flight_parts"].values()) == frames.num_rows == 30
        assert sum(report["cross_part_flights"].values()) == 10
        assert sum(1 for p, _ in assignment if p == "part3") == 10


def test_pinned_refuses_a_list_that_splits_one_flight_id(tmp_path: Path):
    frames, objects = cross_part_tables(10)
    given_, _ = assign_splits(frames, objects, strategy="random", seed=1)
    pinned = tmp_path / "pinned.csv"
    write_splits_csv(pinned, given_)
    got, _ = assign_splits(frames, objects, pinned=pinned)
    assert got == given_
    fid = next(f for p, f in given_ if p == "part3")
    other = next(s for s in SPLITS if s != given_[("part3", fid)])
    write_splits_csv(pinned, {**given_, ("part3", fid): other})
    with pytest.raises(AOTFormatError, match=f"flight {fid} is split across splits"):
        assign_splits(frames, objects, pinned=pinned)


def test_stages_twice_give_byte_identical_outputs(tmp_path: Path):
    from tests.stage_cmds import dvc_argv
    from tests.test_ingest import FA, FB, T0, make_flight, write_tree

    work = tmp_path / "work"
    raw = write_tree(work / "data" / "raw", {
        "part1": [make_flight(FA, list(range(0, 40))), make_flight(FB, list(range(2, 37)))],
        "part2": [make_flight(FA, list(range(0, 30)), t0=T0 + 10**12)]},
        {"part1": [{"flight_id": FA, "framemin": 0, "framemax": 30}, {"flight_id": FB, "framemin": 2, "framemax": 36}],
         "part2": [{"flight_id": FA, "framemin": 5, "framemax": 25}]})
    assert raw.is_dir()
    shutil.copy(REPO / "params.yaml", work / "params.yaml")
    env = {**os.environ, "PYTHONPATH": str(REPO)}

    def run() -> dict[str, str]:
        for stage in ("ingest", "fix_labels", "subsample", "split"):
            subprocess.run([sys.executable, "-m", f"stages.{stage}", *dvc_argv(stage)], cwd=work, env=env,
                           check=True, capture_output=True)
        return {str(p.relative_to(work)): hashlib.sha256(p.read_bytes()).hexdigest()
                for d in ("data/interim", "data/curated") for p in sorted((work / d).iterdir())}

    first = run()
    assert set(first) >= {"data/interim/frames.parquet", "data/interim/objects.parquet", "data/interim/rejects.parquet",
                          "data/interim/objects_fixed.parquet", "data/curated/label_fixes.parquet",
                          "data/curated/frames.parquet", "data/curated/objects.parquet", "data/curated/splits.csv",
                          "data/interim/ingest_metrics.json", "data/curated/split_metrics.json"}
    assert run() == first
