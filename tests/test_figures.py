"""The paper's figures 1 and 2: .dat files as pgfplots reads them, .tex, and deterministic PNGs."""

from __future__ import annotations

import re

import numpy as np
import polars as pl
import pytest

from pipeline import depthbins
from pipeline.reporting import figures
from pipeline.aot.classes import CLASSES
from pipeline.reporting.datasheet import load_split_objects
from pipeline.shards.writer import ShardOptions, shard_dataset
from tests.shard_tree import make_tree

SPLITS = ("train", "val", "test")
TEX_SOURCES_RE = re.compile(r"\\addplot table \[([^\]]*)\] \{([^}]*)\}")


@pytest.fixture(scope="module")
def figs(tmp_path_factory):
    root = tmp_path_factory.mktemp("figs")
    tree = make_tree(root)
    shard_dataset(tree["curated"], tree["raw"], root / "shards", ShardOptions())
    objects = load_split_objects(root / "shards")
    out = root / "figures"
    paths = figures.write_figures(out, objects)
    return {"out": out, "paths": paths, "objects": objects, "curated": tree["curated"]}


def paper_columns(tex: str) -> tuple[set[str], set[str]]:
    """Column names and data files the figure code reads (the paper's own \\addplot lines)."""
    columns, files = set(), set()
    for opts, file in TEX_SOURCES_RE.findall(tex):
        files.add(file)
        for opt in opts.split(","):
            name, _, value = opt.strip().partition("=")
            if name in ("x", "y"):
                columns.add(value)
    return columns, files


def test_dat_files_have_the_paper_columns_and_sum_to_100(figs):
    for dat, tex in ((figures.CLASS_DAT, figures.CLASS_TEX), (figures.DEPTH_DAT, figures.DEPTH_TEX)):
        columns, files = paper_columns((figs["out"] / tex).read_text())
        assert files == {f"figures/{dat}"}
        df = pl.read_csv(figs["out"] / dat)
        assert columns <= set(df.columns) and set(SPLITS) <= columns
        bars = df[:-1]  # the last row closes the last `ybar interval` bar
        for s in SPLITS:
            assert bars[s].sum() == pytest.approx(100.0, abs=1e-4)
        assert df.row(-1)[1:] == df.row(-2)[1:]
    depth = pl.read_csv(figs["out"] / figures.DEPTH_DAT)
    assert depth["bin"].to_list() == [0, 100, 200, 300, 400, 500, 600, 700]
    cls = pl.read_csv(figs["out"] / figures.CLASS_DAT)
    assert cls.columns[0] == "x" and cls["x"].to_list() == list(range(len(CLASSES) + 1))


def test_dat_values_are_the_relative_occurrences(figs):
    obj_schema_frames = pl.read_parquet(figs["curated"] / "objects.parquet").join(
        pl.read_csv(figs["curated"] / "splits.csv"), on=["part", "flight_id"])
    cls = pl.read_csv(figs["out"] / figures.CLASS_DAT)[:-1]
    depth = pl.read_csv(figs["out"] / figures.DEPTH_DAT)[:-1]
    for s in SPLITS:
        o = obj_schema_frames.filter(pl.col("split") == s)
        expected = [100.0 * o.filter(pl.col("class") == c).height / o.height for c in CLASSES]
        np.testing.assert_allclose(cls[s].to_numpy(), expected, atol=1e-5)
        r = o["range_m"].drop_nulls().to_numpy()
        r = r[r < 700]
        counts = [((r >= lo) & (r < lo + 100)).sum() for lo in range(0, 700, 100)]
        np.testing.assert_allclose(depth[s].to_numpy(), 100.0 * np.array(counts) / len(r), atol=1e-5)


def test_tex_is_the_paper_figure(figs):
    cls = (figs["out"] / figures.CLASS_TEX).read_text()
    assert "ybar interval" in cls and "ymode=log" in cls and "xticklabels = {" + ",".join(CLASSES) + "}" in cls
    depth = (figs["out"] / figures.DEPTH_TEX).read_text()
    assert "ybar interval" in depth and "xmin=-30, xmax=730" in depth and "\\label{fig:depthdist}" in depth
    ymax = int(re.search(r"ymax=(\d+)", depth).group(1))
    assert ymax >= 30 and ymax >= pl.read_csv(figs["out"] / figures.DEPTH_DAT)[:, 1:].max_horizontal().max()


def test_two_runs_give_byte_identical_figures(figs, tmp_path):
    again = figures.write_figures(tmp_path, figs["objects"])
    assert [p.name for p in again] == [p.name for p in figs["paths"]]
    for a, b in zip(figs["paths"], again):
        assert a.read_bytes() == b.read_bytes(), a.name
    png = (figs["out"] / figures.CLASS_PNG).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and b"Software" not in png and b"tIME" not in png


def test_png_changes_with_the_data(figs, tmp_path):
    shifted = {s: figs["objects"][s].head(max(1, figs["objects"][s].height // 2)) for s in SPLITS}
    figures.plot_class_png(tmp_path / "c.png", figures.class_distribution(shifted))
    assert (tmp_path / "c.png").read_bytes() != (figs["out"] / figures.CLASS_PNG).read_bytes()


def test_empty_split_gives_zeros_not_an_error(figs, tmp_path):
    objects = dict(figs["objects"])
    objects["val"] = objects["val"].clear()
    figures.write_figures(tmp_path, objects)
    df = pl.read_csv(tmp_path / figures.DEPTH_DAT)
    assert df["val"].sum() == 0.0 and df[:-1]["train"].sum() == pytest.approx(100.0, abs=1e-4)


def test_depth_counts_use_the_shared_bins():
    o = pl.DataFrame({"class": ["Bird"] * 6, "range_m": [0.0, 99.9, 100.0, 699.9, 700.0, None]},
                     schema={"class": pl.String, "range_m": pl.Float64})
    counts = figures.depth_counts(o)
    assert counts.tolist() == [2, 1, 0, 0, 0, 0, 1] and len(counts) == depthbins.NUM_BINS
