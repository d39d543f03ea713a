"""Planted label defects (pipeline/sources/synthetic/defects.py): each kind is planted where its truth says, the
tree holds exactly the planted values, the image run plants the same, and the default plants none."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import polars as pl
import pytest
import yaml

from pipeline.core.params import ParamsError
from pipeline.sources.synthetic import generate
from pipeline.sources.synthetic.defects import KINDS, TRUTH_NAME, defect_options, read_truth

GT = "ImageSets/groundtruth.json"
PROFILE = Path(__file__).resolve().parents[1] / "profiles" / "planted.yaml"
# High rates, so that a small tree has every kind.
RATES = {"seed": 3, "range_track_scale": 0.2, "range_track_offset": 0.2, "range_stretch": 0.3, "class_track": 0.2,
         "id_switch": 1.0, "range_frame": 0.05, "class_frame": 0.05, "box_shift": 0.05, "box_scale": 0.05,
         "box_placeholder": 0.3, "overlooked": 0.05, "spurious": 0.05}
TREE = dict(seed=5, parts=["part1", "part2", "part3"], flights=18, seconds=20.0, images=False, workers=1,
            progress=False)


@pytest.fixture(scope="module")
def planted(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("planted") / "raw"
    generate(out, defects=RATES, **TREE)
    return out


def _labels(root: Path) -> dict:
    """(part, flight, frame) -> {object_id: entity}, and the frames present."""
    out = defaultdict(dict)
    for part in TREE["parts"]:
        for fid, sample in json.loads((root / part / GT).read_text())["samples"].items():
            for e in sample["entities"]:
                key = (part, fid, e["blob"]["frame"])
                out[key]
                if "id" in e:
                    assert e["id"] not in out[key], f"{key}: id {e['id']} twice in one frame"
                    out[key][e["id"]] = e
    return out


def _box(e) -> str:
    return " ".join(f"{float(v):g}" for v in e["bb"])


def test_every_kind_is_planted_and_the_tree_holds_the_planted_values(planted, tmp_path):
    truth = read_truth(planted / TRUTH_NAME)
    assert set(truth["kind"]) == set(KINDS)
    clean_root = tmp_path / "clean"
    generate(clean_root, **TREE)
    tree, clean = _labels(planted), _labels(clean_root)
    assert set(tree) == set(clean), "the same frames: defects change labels, never the frames"
    for r in truth.iter_rows(named=True):
        key = (r["part"], r["flight_id"], r["frame"])
        here, before = tree[key], clean[key]
        if r["kind"] == "overlooked":
            assert r["object_id"] not in here and _box(before[r["object_id"]]) == r["true_value"]
        elif r["kind"] == "spurious":
            assert r["object_id"] not in before and _box(here[r["object_id"]]) == r["planted_value"]
        elif r["field"] == "class":
            assert r["true_object_id"] in before and r["true_object_id"] not in here
            assert r["object_id"] in here and r["object_id"] not in before
        elif r["field"] == "range_m":
            e, b = here[r["object_id"]], before[r["object_id"]]
            assert math.isclose(e["blob"]["range_distance_m"], float(r["planted_value"]))
            assert math.isclose(b["blob"]["range_distance_m"], float(r["true_value"]))
            assert e["blob"]["range_distance_m"] >= 20 and e["bb"] == b["bb"]
        else:
            assert _box(here[r["object_id"]]) == r["planted_value"] and _box(before[r["object_id"]]) == r["true_value"]
    # every other label is untouched
    touched = {(r["part"], r["flight_id"], r["frame"], r["true_object_id"]) for r in truth.iter_rows(named=True)}
    for key, objects in clean.items():
        for oid, e in objects.items():
            if (*key, oid) not in touched:
                assert tree[key][oid] == e, (key, oid)


def test_the_kinds_look_as_described(planted):
    truth = read_truth(planted / TRUTH_NAME)
    events = truth.group_by("kind", "defect").agg(pl.len().alias("n"), pl.col("object_id").n_unique().alias("ids"),
                                                  pl.col("true_value").first(), pl.col("planted_value").first())
    per = {k: events.filter(pl.col("kind") == k) for k in KINDS}
    for kind in ("range_frame", "class_frame", "box_shift", "box_scale", "box_placeholder", "overlooked"):
        assert (per[kind]["n"] == 1).all(), kind
    assert (per["range_stretch"]["n"].is_between(5, 20)).all()
    assert (per["id_switch"]["ids"] == 2).all() and (per["id_switch"]["n"] >= 2).all()
    assert (per["spurious"]["n"] <= 3).all()
    for r in per["box_placeholder"].iter_rows(named=True):
        assert r["planted_value"].endswith(" 16 16") and max(map(float, r["true_value"].split()[2:])) >= 48
    for r in per["class_frame"].vstack(per["class_track"]).iter_rows(named=True):
        groups = ({"Bird", "Flock", "Airborne"}, {"Airplane", "Helicopter"})
        assert any({r["true_value"], r["planted_value"]} <= g for g in groups) and r["true_value"] != r["planted_value"]
    for r in per["range_track_scale"].iter_rows(named=True):
        k = float(r["planted_value"]) / float(r["true_value"])
        assert 1.55 <= max(k, 1 / k) <= 3.05


def test_labels_only_and_image_runs_plant_the_same(tmp_path):
    small = {**TREE, "parts": ["part1"], "flights": 2, "seconds": 6.0, "width": 96, "height": 80, "hfov_deg": 2.66,
             "vfov_deg": 2.22}
    generate(tmp_path / "labels", defects=RATES, **small)
    generate(tmp_path / "images", defects=RATES, **{**small, "images": True})
    for name in (f"part1/{GT}", TRUTH_NAME):
        assert (tmp_path / "labels" / name).read_bytes() == (tmp_path / "images" / name).read_bytes()


def test_no_defects_no_truth_and_the_same_tree(tmp_path, planted):
    generate(tmp_path / "a", **TREE)
    generate(tmp_path / "b", defects=None, **TREE)
    assert not (tmp_path / "a" / TRUTH_NAME).exists()
    assert (tmp_path / "a" / "part1" / GT).read_bytes() == (tmp_path / "b" / "part1" / GT).read_bytes()
    zero = {k: 0.0 for k in KINDS}
    generate(tmp_path / "c", defects=zero, **TREE)
    assert (tmp_path / "a" / "part1" / GT).read_bytes() == (tmp_path / "c" / "part1" / GT).read_bytes()
    assert read_truth(tmp_path / "c" / TRUTH_NAME).height == 0
    # regenerating without defects removes an earlier truth
    generate(tmp_path / "c", **TREE)
    assert not (tmp_path / "c" / TRUTH_NAME).exists()


def test_same_seed_same_truth_other_seed_other_truth(tmp_path, planted):
    generate(tmp_path / "a", defects=RATES, **TREE)
    assert (tmp_path / "a" / TRUTH_NAME).read_bytes() == (planted / TRUTH_NAME).read_bytes()
    generate(tmp_path / "b", defects={**RATES, "seed": 4}, **TREE)
    assert (tmp_path / "b" / TRUTH_NAME).read_bytes() != (planted / TRUTH_NAME).read_bytes()


@pytest.mark.parametrize("cfg, match", [
    ({"box_shoft": 0.1}, "unknown key"),
    ({"box_shift": 1.5}, r"box_shift: a rate must lie in \[0, 1\]"),
    ({"box_shift": "a lot"}, "expected float"),
    ({"seed": -1}, "seed"),
    ([0.1], "expected a mapping"),
])
def test_bad_defect_params_are_refused(cfg, match):
    with pytest.raises(ParamsError, match=match):
        defect_options(cfg)


def test_the_planted_profile_names_every_kind_and_is_valid():
    cfg = yaml.safe_load(PROFILE.read_text())["download"]["synthetic"]["defects"]
    assert set(cfg) - {"seed"} == set(KINDS)
    opts = defect_options(cfg, str(PROFILE))
    assert all(rate > 0 for rate in opts.rates().values())
