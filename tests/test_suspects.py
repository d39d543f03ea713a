"""The suspects queue (pipeline/review/): planted defects are found and ranked first, clean tracks give nothing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, project_section
from pipeline.predictions import SCHEMA as PRED_SCHEMA
from pipeline.predictions import write_predictions
from pipeline.review import physics
from pipeline.review.model_checks import ModelOptions, depth_disagrees, detector_disagrees, read_variant_predictions
from pipeline.aot.facts import AOT_HFOV_DEG
from pipeline.review.physics import Labels, PhysicsOptions, camera_hfov_deg, prepare_objects
from pipeline.review.queue import SUSPECTS
from pipeline.review.suspects import (model_suspects, physics_suspects, rank_suspects, summary_markdown,
                                      suspects_options, write_queue)

WIDTH, HEIGHT = 2448, 2048
FOCAL = (WIDTH / 2) / math.tan(math.radians(AOT_HFOV_DEG) / 2)
SIZE_M = {"Helicopter": 12.0, "Airplane": 20.0}
T0 = 1_600_000_000_000_000_000


def _track(part, flight, oid, cls, n=40, r0=900.0, r1=500.0, x0=800.0, seed=0, ranged=True):
    """A smooth track at 2 Hz: the range falls linearly, the box is the class size at that range (1 % noise)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        r = r0 + (r1 - r0) * i / (n - 1)
        side = FOCAL * SIZE_M[cls] / r * (1 + 0.01 * rng.standard_normal())
        rows.append({"part": part, "flight_id": flight, "frame": 5 * i, "time_ns": T0 + i * 500_000_000
                     + int(rng.integers(-20, 20)) * 1_000_000, "object_id": oid, "class": cls,
                     "x": x0 + 3.0 * i, "y": 900.0 + 1.5 * i, "w": side, "h": side * 0.6,
                     "range_m": r if ranged else None, "range_m_raw": r if ranged else None,
                     "placeholder_box": False, "planned": ranged, "is_above_horizon": 1})
    return rows


FLIGHTS = {f"{i:032x}": split for i, split in enumerate(["train"] * 4 + ["val"] * 2 + ["test"] * 2)}


def _clean_rows():
    rows = []
    for i, flight in enumerate(FLIGHTS):
        part = "part1" if i % 2 == 0 else "part2"
        rows += _track(part, flight, "Helicopter1", "Helicopter", seed=i, x0=600 + 50 * i)
        rows += _track(part, flight, "Airplane1", "Airplane", r0=1500, r1=1100, seed=100 + i, x0=1400,
                       ranged=i % 2 == 0)
    return rows


def _tables(rows):
    objects = pl.DataFrame(rows, schema_overrides={"range_m": pl.Float64, "range_m_raw": pl.Float64,
                                                   "is_above_horizon": pl.Int8})
    frames = (objects.group_by("part", "flight_id", "frame").agg(pl.col("time_ns").first(), pl.len().alias("n"))
              .with_columns(pl.lit(WIDTH, pl.Int32).alias("width"), pl.lit(HEIGHT, pl.Int32).alias("height")))
    splits = pl.DataFrame({"part": [r["part"] for r in rows], "flight_id": [r["flight_id"] for r in rows]}).unique() \
        .with_columns(pl.col("flight_id").replace_strict(FLIGHTS).alias("split"))
    fixes = pl.DataFrame(schema={"part": pl.String, "flight_id": pl.String, "frame": pl.Int64,
                                 "object_id": pl.String, "rule": pl.String})
    return objects, frames, splits, fixes


def _prepared(rows, fixes=None):
    objects, frames, splits, no_fixes = _tables(rows)
    return prepare_objects(objects, frames, splits, no_fixes if fixes is None else fixes, AOT_HFOV_DEG)


def _edit(rows, flight, oid, frame, **changes):
    for r in rows:
        if (r["flight_id"], r["object_id"], r["frame"]) == (flight, oid, frame):
            r.update(changes)
            return r
    raise KeyError((flight, oid, frame))


F = list(FLIGHTS)


def _planted():
    rows = _clean_rows()
    big = _edit(rows, F[0], "Helicopter1", 50, w=0, h=0)      # placeholder values, set below
    base = next(r for r in _clean_rows() if (r["flight_id"], r["object_id"], r["frame"]) == (F[0], "Helicopter1", 50))
    cx, cy = base["x"] + base["w"] / 2, base["y"] + base["h"] / 2
    big.update(w=base["w"] * 10, h=base["h"] * 10, x=cx - base["w"] * 5, y=cy - base["h"] * 5)  # 10x, same centre
    _edit(rows, F[2], "Airplane1", 100, **{"class": "Bird"})                                  # a class flip
    _edit(rows, F[1], "Airplane1", 60, x=200.0)                                               # a teleporting box
    spike = _edit(rows, F[3], "Helicopter1", 95, range_m=None)
    spike["range_m"] = 3 * next(r["range_m"] for r in _clean_rows()
                                if (r["flight_id"], r["object_id"], r["frame"]) == (F[3], "Helicopter1", 95))
    return rows


def _found(queue):
    """(check, flight, object, frame) of every check that found a queue row (a row names them all in ``checks``)."""
    return {(c, r["flight_id"], r["object_id"], r["frame"]) for r in queue.iter_rows(named=True)
            for c in r["checks"].split(",")}


def test_clean_tracks_give_no_suspects():
    assert physics_suspects(_prepared(_clean_rows()), PhysicsOptions()).height == 0


def test_planted_defects_are_found_and_ranked_first():
    queue = rank_suspects(physics_suspects(_prepared(_planted()), PhysicsOptions()))
    found = _found(queue)
    assert ("size_vs_range", F[0], "Helicopter1", 50) in found
    assert ("class_change", F[2], "Airplane1", 100) in found
    assert ("box_jump", F[1], "Airplane1", 60) in found
    assert ("range_outlier", F[3], "Helicopter1", 95) in found
    # Nothing else: the frames around the teleport and the spike are not suspects; each label is one row, which
    # names every check that found it (the 10x box is off its track too, the spike off the line around it).
    assert found == {
        ("size_vs_range", F[0], "Helicopter1", 50), ("box_outlier", F[0], "Helicopter1", 50),
        ("class_change", F[2], "Airplane1", 100),
        ("box_jump", F[1], "Airplane1", 60), ("box_outlier", F[1], "Airplane1", 60),
        ("range_outlier", F[3], "Helicopter1", 95), ("range_stretch", F[3], "Helicopter1", 95),
        ("size_vs_range", F[3], "Helicopter1", 95)}
    assert queue.height == 4
    assert queue["rank"].to_list() == list(range(1, queue.height + 1))
    assert queue["score"].is_sorted(descending=True) and queue["score"].is_between(0.5, 1).all()
    assert queue["rank"][0] == 1 and queue["check"][0] in {"box_outlier", "class_change"}   # 10x, 39:1 first
    rows = {(r["flight_id"], r["frame"]): r for r in queue.iter_rows(named=True)}
    flip, teleport, spike, big = rows[(F[2], 100)], rows[(F[1], 60)], rows[(F[3], 95)], rows[(F[0], 50)]
    assert flip["suggested_action"] == "set_class" and flip["suggested_value"] == "Airplane"
    assert teleport["suggested_action"] == "set_box"
    x, y, w, h = map(float, teleport["suggested_value"].split(" "))
    assert x == pytest.approx(1400 + 3 * 12, abs=1)                     # interpolated between its neighbours
    assert spike["suggested_action"] == "set_range"
    assert big["suggested_action"] == "set_box" and big["split"] == "train"   # the box disagrees with its track
    assert "size 10.01x; also found by size_vs_range (0.77)" in big["evidence"]
    size_row = physics.size_vs_range(_prepared(_planted()).objects, PhysicsOptions()).filter(pl.col("frame") == 50)
    assert "vs Helicopter median 12.0 m: 9.9" in size_row["evidence"][0]
    clean_range = 900 + (500 - 900) * 19 / 39                          # frame 95 before the spike
    assert float(spike["suggested_value"]) == pytest.approx(clean_range, abs=15)
    for r in rows.values():   # one decision each, the first being the suggestion
        assert [(d["frame"], d["action"], d["value"]) for d in r["decisions"]] == [
            (r["frame"], r["suggested_action"], r["suggested_value"])]


def test_placeholders_and_clipped_boxes_are_not_sized():
    rows = _clean_rows()
    # A 16 x 16 placeholder at 5 km would imply a 41 m helicopter: its size says nothing, so no suspect.
    _edit(rows, F[0], "Helicopter1", 50, w=16.0, h=16.0, placeholder_box=True, range_m=5000.0)
    _edit(rows, F[0], "Helicopter1", 55, w=16.0, h=16.0, placeholder_box=True)
    assert physics.size_vs_range(_prepared(rows).objects, PhysicsOptions()).height == 0
    rows = _clean_rows()
    _edit(rows, F[0], "Helicopter1", 50, w=500.0, h=300.0)
    fixes = pl.DataFrame({"part": ["part1"], "flight_id": [F[0]], "frame": [50], "object_id": ["Helicopter1"],
                          "rule": ["box_clipped"]})
    assert physics.size_vs_range(_prepared(rows).objects, PhysicsOptions()).height == 1
    clipped = physics.size_vs_range(_prepared(rows, fixes).objects, PhysicsOptions())
    assert clipped.height == 0


def test_range_outlier_lets_a_closest_approach_pass():
    rows = _track("part1", F[0], "Helicopter1", "Helicopter", n=30, r0=400, r1=400)
    for i, r in enumerate(rows):        # a V: 400 m -> 40 m -> 400 m at 60 m/s, ranges smooth
        r["range_m"] = 40.0 + abs(i - 15) * 30.0
    assert physics.range_outlier(_prepared(rows).objects, PhysicsOptions()).height == 0


def test_box_jump_step_marks_the_frame_it_lands_on():
    rows = _track("part1", F[0], "Airplane1", "Airplane", ranged=False)
    for r in rows:
        if r["frame"] >= 100:
            r["x"] += 1500.0                      # the track continues 1500 px away (an identity switch)
    out = physics.box_jump(_prepared(rows).objects, PhysicsOptions())
    assert out["frame"].to_list() == [100] and out["suggested_action"].to_list() == ["drop_object"]


def test_whole_queue_bytes_are_deterministic(tmp_path):
    rows = _planted()
    a = rank_suspects(physics_suspects(_prepared(rows), PhysicsOptions()))
    b = rank_suspects(physics_suspects(_prepared(list(reversed(rows))), PhysicsOptions()))
    write_queue(tmp_path / "a.parquet", tmp_path / "a.md", a, top_n=5, model_checks=False)
    write_queue(tmp_path / "b.parquet", tmp_path / "b.md", b, top_n=5, model_checks=False)
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()
    assert (tmp_path / "a.md").read_bytes() == (tmp_path / "b.md").read_bytes()
    back = pl.read_parquet(tmp_path / "a.parquet")
    assert back.columns == SUSPECTS.names and back.schema["rank"] == pl.Int64 and back.schema["frame"] == pl.Int64
    md = (tmp_path / "a.md").read_text()
    assert "| physics | box_jump | 1 |" in md and "## Top 4" in md and str(tmp_path) not in md


# ------------------------------------------------------------------------------------------- model-assisted

def _relabel(labels, split_from, split_to):
    """The labels of one split's flights, presented as another split (stale predictions, say)."""
    tracks = labels.tracks.filter(pl.col("split") == split_from).with_columns(pl.lit(split_to).alias("split"))
    return Labels(labels.objects.filter(pl.col("track").is_in(tracks["track"].implode())), tracks)


def _detections(labels, *, swap=None, depth_scale=None):
    """A detection on every val/test label (its box moved 1 px, its class, score 0.9, depth = its range) and a weak
    false alarm 40 px beside it, as a real detector gives."""
    out = []
    named = labels.objects.join(labels.tracks, on="track").with_columns(pl.col("class").cast(pl.String))
    for r in named.filter(pl.col("split").is_in(["val", "test"])).iter_rows(named=True):
        key = f"{r['part']}_{r['flight_id']}_{r['frame']:06d}"
        cls, score = r["class"], 0.9
        depth = r["range_m"] if r["range_m"] is not None else 800.0
        if swap and (r["flight_id"], r["object_id"], r["frame"]) == swap:
            cls, score = "Airplane", 0.99
        if depth_scale and (r["flight_id"], r["object_id"], r["frame"]) == depth_scale[0]:
            depth = depth * depth_scale[1]
        out.append({"key": key, "x": r["x"] + 1, "y": r["y"], "w": r["w"], "h": r["h"], "score": score,
                    "class": cls, "depth_m": depth, "depth_probs": None, "split": r["split"]})
        out.append({"key": key, "x": r["x"] + 40, "y": r["y"] + 40, "w": 10.0, "h": 10.0, "score": 0.05,
                    "class": "Bird", "depth_m": 300.0, "depth_probs": None, "split": r["split"]})
    return out


def _write(root: Path, variant: str, dets, *, depth: bool, splits=("val", "test")):
    for split in splits:
        rows = [{k: v for k, v in d.items() if k != "split"} | ({} if depth else {"depth_m": None})
                for d in dets if d["split"] == split]
        table = pl.DataFrame(rows, schema={n: pl.from_arrow(PRED_SCHEMA.empty_table())[n].dtype
                                           for n in PRED_SCHEMA.names}).to_arrow().cast(PRED_SCHEMA)
        write_predictions(root / variant / "seed0" / f"{split}.parquet", table)


VARIANTS = {"2d_only": {"depth": None}, "log_sl1": {"depth": {"head": "regression"}},
            "cls_ce": {"depth": {"head": "classification"}}}


def test_detector_and_depth_disagreements_only_on_held_out_frames(tmp_path):
    obj = _prepared(_clean_rows())
    val_flight = F[4]
    swapped = (val_flight, "Helicopter1", 50)
    far = (F[6], "Helicopter1", 100)
    dets = _detections(obj, swap=swapped, depth_scale=(far, 0.25))
    _write(tmp_path, "2d_only", dets, depth=False)
    _write(tmp_path, "log_sl1", dets, depth=True)
    _write(tmp_path, "cls_ce", dets, depth=True)
    # A train.parquet of confident contradictions is never read: the models trained on those frames.
    train_dets = [d | {"class": "Bird", "score": 0.99} for d in _detections(_relabel(obj, "train", "val"))]
    _write(tmp_path, "2d_only", [d | {"split": "train"} for d in train_dets], depth=False, splits=("train",))
    queue = rank_suspects(model_suspects(obj, tmp_path, VARIANTS, ModelOptions()))
    found = _found(queue)
    assert found == {("detector_disagrees", *swapped), ("depth_disagrees", *far)}
    assert set(queue["split"]) <= {"val", "test"} and set(queue["source"]) == {"model"}
    det = queue.filter(pl.col("check") == "detector_disagrees").row(0, named=True)
    assert det["suggested_action"] == "set_class" and det["suggested_value"] == "Airplane" and det["score"] > 0.75
    dep = queue.filter(pl.col("check") == "depth_disagrees").row(0, named=True)
    assert dep["suggested_action"] == "set_range" and "2 of 2 depth variants" in dep["evidence"]


def test_detector_placeholder_labels_get_no_row():
    rows = _clean_rows()
    obj = _prepared(rows)
    preds = pl.DataFrame(_detections(obj, swap=(F[4], "Helicopter1", 50))).with_columns(
        pl.lit("x.parquet").alias("file"))
    assert detector_disagrees(obj, preds, ModelOptions()).height == 1
    _edit(rows, F[4], "Helicopter1", 50, placeholder_box=True)
    assert detector_disagrees(_prepared(rows), preds, ModelOptions()).height == 0


def test_predictions_of_training_frames_are_refused(tmp_path):
    obj = _prepared(_clean_rows())
    _write(tmp_path, "log_sl1", _detections(_relabel(obj, "train", "test")), depth=True, splits=("test",))
    with pytest.raises(AOTFormatError, match="not a curated test frame"):
        depth_disagrees(obj, {"log_sl1": read_variant_predictions(tmp_path, "log_sl1")}, ModelOptions())


def test_missing_predictions_folder_is_a_clear_error(tmp_path):
    obj = _prepared(_clean_rows())
    _write(tmp_path, "2d_only", _detections(obj), depth=False)
    with pytest.raises(AOTFormatError, match=r"cls_ce/seed0: predictions of variant .cls_ce., seed 0 not found.*train@cls_ce`"):
        model_suspects(obj, tmp_path, VARIANTS, ModelOptions())
    with pytest.raises(ParamsError, match="detector_variant"):
        model_suspects(obj, tmp_path, VARIANTS, ModelOptions(detector_variant="yolo"))


# ------------------------------------------------------------------------------------------------- params

def test_project_params_are_the_code_defaults():
    opts = suspects_options(project_section("suspects"))
    assert opts == suspects_options({})
    assert opts.physics == PhysicsOptions() and opts.model == ModelOptions()


@pytest.mark.parametrize("cfg, match", [
    ({"size_min_facter": 2.0}, "unknown key"),
    ({"top_n": 2.5}, "expected int"),
    ({"range_window": 0}, "range_window"),
    ({"size_min_factor": 1.0}, "size_min_factor"),
    ({"detector_max_quality": 1.5}, "detector_max_quality"),
    ({"hfov_deg": 500}, "hfov_deg"),
    ({"detector_variant": 3}, "expected str"),
])
def test_bad_params_are_refused(cfg, match):
    with pytest.raises(ParamsError, match=match):
        suspects_options(cfg)


def test_camera_follows_the_data_source():
    assert camera_hfov_deg(None, {"source": "synthetic", "synthetic": {"hfov_deg": 14.18}}) == 14.18
    assert camera_hfov_deg(None, {"source": "s3"}) == AOT_HFOV_DEG
    assert camera_hfov_deg(30.0, {"source": "synthetic", "synthetic": {"hfov_deg": 14.18}}) == 30.0


def test_markdown_lists_every_check():
    md = summary_markdown(rank_suspects(physics_suspects(_prepared(_clean_rows()), PhysicsOptions())), top_n=3,
                          model_checks=True)
    for check in ("size_vs_range", "class_change", "box_jump", "range_outlier", "detector_disagrees",
                  "depth_disagrees"):
        assert f"| {check} | 0 | -- |" in md
