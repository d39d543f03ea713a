"""The curation stage mains (ingest, fix_labels, subsample, split, shard, histograms) on a small tree with AOT's
irregular frame times: every record accounted for, params read strictly, time taken from the image names."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import yaml

from pipeline.curation.split import SplitOptions, split_options
from pipeline.curation.subsample import SubsampleOptions, subsample_options
from pipeline.core.params import ParamsError, project_section
from pipeline.sources.manifest import write_manifest
from tests.accounting import check_curation_accounting
from tests.test_ingest import FA, FB, T0, make_flight, write_tree
from tests.stage_cmds import dvc_argv

REPO = Path(__file__).resolve().parents[1]
FC = "c" * 32
FRAMES = list(range(1, 121))


def irregular_times(seed: int, t0: int = T0):
    """AOT's frames are 55-235 ms apart, not 100 ms: a time per frame number from seeded random steps."""
    steps = np.random.default_rng(seed).integers(55_000_000, 235_000_001, size=len(FRAMES))
    times = dict(zip(FRAMES, (t0 + np.cumsum(steps)).tolist()))
    return times.__getitem__, times


def glitchy(f: int):
    """A helicopter closing at 20 m/s, with a glitch run (frames 40-63) and a placeholder bird."""
    r = 900.0 - 2.0 * f
    if 40 <= f <= 63:
        r = 2.0 + f % 5 if f % 2 else 1200.0 + f
    return [("Helicopter1", r, (100.0 + f, 200.0, 24.0, 12.0)), ("Bird2", None, (400.0, 300.0, 6.0, 6.0))]


@pytest.fixture
def work(tmp_path: Path, monkeypatch) -> Path:
    times_a, _ = irregular_times(1)
    times_b, _ = irregular_times(2, T0 + 10**12)
    times_c, _ = irregular_times(3, T0 + 2 * 10**12)
    write_tree(tmp_path / "data/raw", {
        "part1": [make_flight(FA, FRAMES, objects=glitchy, times=times_a), make_flight(FB, FRAMES, times=times_b)],
        "part2": [make_flight(FC, FRAMES, times=times_c)],
        "part3": [make_flight(FA, FRAMES, objects=glitchy, times=lambda f: times_a(f) + 40_000_000)],
    }, {p: [{"flight_id": fid, "framemin": 5, "framemax": 110} for fid in fids]
        for p, fids in {"part1": [FA, FB], "part2": [FC], "part3": [FA]}.items()})
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["ingest"]["match_manifest"] = False  # no images: every frame of the labels
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def run_curation() -> None:
    from stages import fix_labels, ingest, split, subsample

    for stage in (ingest, fix_labels, subsample, split):
        assert stage.main(dvc_argv(stage.__name__.split('.')[-1])) == 0, stage.__name__


def test_curation_mains_account_for_every_record(work: Path):
    run_curation()
    check_curation_accounting(work, sharded=False)
    fix = json.loads((work / "data/curated/fix_labels_metrics.json").read_text())
    # FA's glitch run in both cameras: frames 39..64 of the planned object, ranges dropped (the default)
    assert fix["by_rule"]["glitch_run"] == 2 * 26 and fix["by_rule"]["placeholder_box"] > 0
    fixed = pl.read_parquet(work / "data/interim/objects_fixed.parquet")
    run = fixed.filter((pl.col("flight_id") == FA) & pl.col("frame").is_between(39, 64) & (pl.col("object_id") == "Helicopter1"))
    assert run.height == 52 and run["range_m"].null_count() == 52 and run["range_m_raw"].null_count() == 0
    assert fixed.filter(pl.col("object_id") == "Bird2")["placeholder_box"].all()
    splits = pl.read_csv(work / "data/curated/splits.csv")
    assert splits.filter(pl.col("flight_id") == FA)["split"].n_unique() == 1  # both cameras, one split


def test_time_comes_from_the_image_names_and_the_grid_from_frame_numbers(work: Path):
    run_curation()
    frames = pl.read_parquet(work / "data/interim/frames.parquet")
    assert (frames["img_name"].str.slice(0, 19).cast(pl.Int64) == frames["time_ns"]).all()
    gaps = frames.filter((pl.col("part") == "part1") & (pl.col("flight_id") == FA)).sort("frame")["time_ns"].diff()
    assert gaps.min() >= 55_000_000 and gaps.max() <= 235_000_000 and gaps.n_unique() > 50  # not 100 ms
    curated = pl.read_parquet(work / "data/curated/frames.parquet")
    assert curated.height and (curated["frame"] % 5 == 0).all()  # the 2 Hz grid is on frame numbers
    # the range-jump rule measures dt from the times: a 20 m/s closing over 55-235 ms steps is never flagged
    audit = pl.read_parquet(work / "data/curated/label_fixes.parquet")
    jumps = audit.filter((pl.col("rule") == "range_jump") & ~pl.col("frame").is_between(39, 64))
    assert jumps.height == 0


def test_shard_and_histograms_mains_count_quarantined_frames(work: Path, capsys):
    from stages import histograms, shard

    run_curation()
    assert shard.main(dvc_argv("shard")) == 0  # no images were written: every curated frame is quarantined, none lost
    counts = check_curation_accounting(work)
    assert counts["samples"] == 0 and counts["quarantined"] == counts["curated_frames"] > 0
    assert histograms.main(dvc_argv("histograms")) == 2  # no download manifest: one clear line, naming it
    assert "data/raw/manifest.parquet" in capsys.readouterr().err
    write_manifest(work / "data/raw/manifest.parquet", [])
    assert histograms.main(dvc_argv("histograms")) == 0
    sheet = (work / "results/datasheet.md").read_text()
    assert "## Flights recorded by several cameras" in sheet and "## Placeholder boxes per distance bin" in sheet


def test_a_typo_in_a_curation_section_is_refused(work: Path, capsys):
    from stages import fix_labels

    params = yaml.safe_load((work / "params.yaml").read_text())
    params["fix_labels"]["glitch_rate_mp"] = 300
    (work / "params.yaml").write_text(yaml.safe_dump(params))
    assert fix_labels.main(dvc_argv("fix_labels")) == 2   # one line naming the file, the section and the key; no traceback
    err = capsys.readouterr().err
    assert err.startswith("fix_labels: error: ") and "glitch_rate_mp" in err and err.count("\n") == 1


STAGES = ("code_deps", "download", "ingest", "fix_labels", "subsample", "split", "shard", "histograms", "detector",
          "features", "train", "evaluate", "runtime", "suspects", "review", "export", "tables")


@pytest.mark.parametrize("name", STAGES)
def test_every_stage_answers_help_without_running(name, tmp_path, monkeypatch, capsys):
    import importlib

    monkeypatch.chdir(tmp_path)   # an empty folder: a stage that ran would fail or write here
    with pytest.raises(SystemExit) as done:
        importlib.import_module(f"stages.{name}").main(["--help"])
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: python -m stages.{name}")
    assert list(tmp_path.iterdir()) == []


def test_subsample_and_split_options_are_strict_and_equal_params_yaml():
    from pipeline.curation.ingest import IngestOptions, ingest_options

    assert ingest_options(project_section("ingest")) == IngestOptions()
    with pytest.raises(ParamsError, match="ingest.workers"):
        ingest_options({"workers": 1.5})
    with pytest.raises(ParamsError, match="match_manifests"):
        ingest_options({"match_manifests": False})
    assert subsample_options(project_section("subsample")) == SubsampleOptions()
    assert split_options(project_section("split")) == SplitOptions()
    with pytest.raises(ParamsError, match="keep_every"):
        subsample_options({"keep_every": 2.5})
    with pytest.raises(ParamsError, match="phase"):
        subsample_options({"keep_every": 5, "phase": 5})
    with pytest.raises(ParamsError, match="candidate"):
        split_options({"candidate": 3})
    with pytest.raises(ParamsError, match="fractions"):
        split_options({"fractions": [0.5, 0.5]})
