"""results/datasheet.md: counts per split, label fixes per rule, split balance, provenance."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.curation.divergence import js_divergence
from pipeline.reporting.datasheet import cross_part_flights, split_balance, write_datasheet
from pipeline.core.errors import AOTFormatError
from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.shard_tree import FLIGHT_A, image_path, make_tree

PARAMS = {"download": {"source": "synthetic", "synthetic": {"seed": 7}}, "shard": {"strict": False},
          "train": {"epochs": 3}}


@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    root = tmp_path_factory.mktemp("sheet")
    tree = make_tree(root)
    image_path(tree["raw"], "part2", FLIGHT_A, 0).unlink()  # one quarantined frame
    shard_dataset(tree["curated"], tree["raw"], root / "shards", ShardOptions())
    kwargs = dict(shard_root=root / "shards", curated_dir=tree["curated"],
                  raw_manifest=tree["raw"] / "manifest.parquet", params=PARAMS)
    text = write_datasheet(root / "datasheet.md", **kwargs)
    return {"root": root, "text": text, "kwargs": kwargs, **tree}


def table_rows(text: str, heading: str) -> list[list[str]]:
    section = text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    rows = [line.strip("|").split("|") for line in section.splitlines() if line.startswith("|")]
    return [[c.strip() for c in r] for r in rows[2:]]


def test_js_divergence():
    assert js_divergence(np.array([1, 2, 3]), np.array([2, 4, 6])) == pytest.approx(0.0)
    assert js_divergence(np.array([1, 0]), np.array([0, 5])) == pytest.approx(1.0)
    p, q = np.array([3, 1, 0]), np.array([1, 1, 1])
    assert js_divergence(p, q) == pytest.approx(js_divergence(q, p))
    assert 0 < js_divergence(p, q) < 1
    assert js_divergence(np.zeros(3), q) is None


def test_split_counts_match_the_shards(sheet):
    rows = {r[0]: r for r in table_rows(sheet["text"], "Splits")}
    # train: 2 flight ids (FLIGHT_A in two parts, FLIGHT_D), 15 curated frames, one quarantined
    assert rows["train"][1:4] == ["2", "14", "1"]
    assert rows["val"][1:4] == ["1", "5", "0"] and rows["test"][1:4] == ["1", "5", "0"]
    objects = pl.read_parquet(sheet["curated"] / "objects.parquet").join(
        pl.read_csv(sheet["curated"] / "splits.csv"), on=["part", "flight_id"])
    val = objects.filter(pl.col("split") == "val")
    assert rows["val"][4] == str(val.height) and rows["val"][5] == str(val["range_m"].is_not_null().sum())
    classes = {r[0]: r[1:] for r in table_rows(sheet["text"], "Objects per class")}
    assert classes["Flock"][1] == str(val.filter(pl.col("class") == "Flock").height)


def test_label_fixes_per_rule_and_quarantine_listed(sheet):
    fixes = table_rows(sheet["text"], "Label fixes and flags")
    expected = pl.read_parquet(sheet["curated"] / "label_fixes.parquet").group_by("rule", "action").len()
    assert sorted((r[0], r[1], int(r[-1])) for r in fixes) == sorted(expected.iter_rows())
    quarantined = table_rows(sheet["text"], "Quarantined frames")
    assert len(quarantined) == 1 and quarantined[0][0] == "train" and quarantined[0][2] == "missing"


def test_balance_section_and_provenance(sheet):
    balance = {r[0]: r[1:] for r in table_rows(sheet["text"], "Split balance")}
    assert set(balance) == {"class", "depth"}
    assert all(v == "n/a" or 0.0 <= float(v) <= 1.0 for row in balance.values() for v in row)
    hashes = dict((r[0].strip("`"), r[1].strip("`")) for r in table_rows(sheet["text"], "Provenance"))
    for split in ("train", "val", "test"):
        path = sheet["root"] / "shards" / split / "manifest.json"
        assert hashes[f"shards/{split}/manifest.json"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert hashes["raw/manifest.parquet"] == hashlib.sha256(
        (sheet["raw"] / "manifest.parquet").read_bytes()).hexdigest()
    text = sheet["text"]
    assert "source: `synthetic`" in text and "`part1`, `part2`" in text and "seed: 7" in text
    assert "epochs" not in text  # only the sections that shape the data
    assert str(sheet["root"]) not in text  # no absolute paths


def test_datasheet_is_deterministic(sheet, tmp_path):
    again = write_datasheet(tmp_path / "d.md", **sheet["kwargs"])
    assert again == sheet["text"] == (sheet["root"] / "datasheet.md").read_text()


def test_split_balance_is_zero_for_identical_splits():
    o = pl.DataFrame({"class": ["Bird", "Drone", "Helicopter"], "range_m": [None, None, 150.0]},
                     schema={"class": pl.String, "range_m": pl.Float64})
    b = split_balance({"train": o, "val": o, "test": pl.concat([o, o])})
    assert all(math.isclose(v, 0.0, abs_tol=1e-12) for h in b.values() for v in h.values())


def test_cross_part_flights_shown_and_a_split_flight_refused(sheet):
    rows = {r[0]: r[1] for r in table_rows(sheet["text"], "Flights recorded by several cameras")}
    assert rows == {"train": "1", "val": "0", "test": "0"}  # FLIGHT_A: part1 and part2, both train
    splits = pl.read_csv(sheet["curated"] / "splits.csv")
    broken = splits.with_columns(pl.when((pl.col("part") == "part2") & (pl.col("flight_id").str.starts_with("a")))
                                 .then(pl.lit("test")).otherwise(pl.col("split")).alias("split"))
    with pytest.raises(AOTFormatError, match="aaaa.*several splits"):
        cross_part_flights(broken)


def test_placeholder_share_per_distance_bin(sheet):
    rows = table_rows(sheet["text"], "Placeholder boxes per distance bin")
    objects = pl.read_parquet(sheet["curated"] / "objects.parquet").filter(pl.col("range_m_raw").is_not_null())
    assert sum(int(r[1]) for r in rows) == objects.height
    assert sum(int(r[2]) for r in rows) == int(objects["placeholder_box"].sum()) > 0
    first = objects.filter(pl.col("range_m_raw") < 100)
    assert rows[0][:3] == ["0-100 m", str(first.height), str(int(first["placeholder_box"].sum()))]
    assert all(float(r[3]) == pytest.approx(int(r[2]) / int(r[1]), abs=5e-4) for r in rows)


SYNTH = {"source": "synthetic", "synthetic": {"seed": 7, "width": 320, "height": 268, "hfov_deg": 8.86,
                                              "vfov_deg": 7.43, "flights": 84, "seconds": 16.0}}


def test_synthetic_departures_name_the_crop_the_native_scale_and_the_flights():
    from pipeline.reporting.datasheet import synthetic_departures

    lines = synthetic_departures({"download": SYNTH, "train": {"input_size": 320}}, {"train": 40, "val": 13, "test": 13})
    text = "\n".join(lines)
    assert lines[0] == "## How the synthetic data departs from AOT"
    assert "320 x 268 px over 8.86 x 7.43 degrees (0.483 mrad/px), a 13.1 % x 13.1 % crop of AOT's 2448 x 2048" in text
    assert "ratio 1.000 (native scale" in text and "nearer than 142 m" in text
    assert "84 flights of 16 s" in text and "66 flight ids in the splits (train 40, val 13, test 13)" in text
    wide = synthetic_departures({"download": {**SYNTH, "synthetic": {**SYNTH["synthetic"], "width": 512, "height": 432,
                                                                     "hfov_deg": 14.18, "vfov_deg": 11.98}},
                                 "train": {"input_size": 320}}, {"train": 1, "val": 1, "test": 1})
    assert any("ratio 0.625 (downscaled: a 6 px bird becomes 3.8 px)" in line for line in wide)


def test_synthetic_departures_only_for_synthetic_data_and_incomplete_sections_say_so():
    from pipeline.reporting.datasheet import synthetic_departures

    counts = {"train": 1, "val": 1, "test": 1}
    assert synthetic_departures({"download": {"source": "s3"}}, counts) == []
    lacking = synthetic_departures({"download": {"source": "synthetic", "synthetic": {"seed": 7}}}, counts)
    assert "lacks width, height, hfov_deg, vfov_deg, flights, seconds" in lacking[2]


def test_datasheet_of_the_fixture_has_the_departures_heading(sheet):
    assert "## How the synthetic data departs from AOT" in sheet["text"]


def test_planted_defects_are_stated_as_assumptions_with_every_kind_and_rate():
    import yaml

    from pipeline.reporting.datasheet import synthetic_departures
    from pipeline.sources.synthetic.defects import KINDS

    counts = {"train": 1, "val": 1, "test": 1}
    default = "\n".join(synthetic_departures({"download": SYNTH}, counts))
    assert "Empty frames (an assumption" in default and "Planted label defects" not in default
    profile = yaml.safe_load((Path(__file__).resolve().parents[1] / "profiles" / "planted.yaml").read_text())
    rates = profile["download"]["synthetic"]["defects"]
    planted = synthetic_departures({"download": {**SYNTH, "synthetic": {**SYNTH["synthetic"], "defects": rates}}},
                                   counts)
    text = "\n".join(planted)
    assert "## Planted label defects (assumptions, not AOT's)" in text and "unmeasured" in text
    for kind, k in KINDS.items():
        assert f"| {kind} | {rates[kind]:g} | {k.unit} |" in text
