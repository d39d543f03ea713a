"""``aotdepth diff`` (pipeline/curation/diff.py): the round trip of a decision -- review/decisions.csv ->
fix_labels -> subsample -> diff -- shows exactly the decided object-frames, their fields before and after and the
decision line behind each; the same through DVC's API for two git revisions."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import polars as pl
import pytest
import yaml

from pipeline.cli import main as cli
from pipeline.core.errors import AOTFormatError
from pipeline.curation.decisions import COLUMNS
from pipeline.curation.diff import diff_sides, read_side, summary, to_markdown
from pipeline.sources.synthetic import generate
from stages import fix_labels, ingest, subsample
from tests.stage_cmds import dvc_argv

ROOT = Path(__file__).resolve().parents[1]
TREE = dict(seed=3, parts=["part1", "part2"], flights=6, seconds=12.0, images=False, workers=1, progress=False)


def _run(project: Path, *stages) -> None:
    cwd = os.getcwd()
    os.chdir(project)
    try:
        for module, name in stages:
            assert module.main(dvc_argv(name)) == 0, name
    finally:
        os.chdir(cwd)


@pytest.fixture(scope="module")
def run_a(tmp_path_factory) -> Path:
    """A curated run of a small labels-only tree: ingest, fix_labels, subsample (no decisions)."""
    project = tmp_path_factory.mktemp("diff") / "a"
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["ingest"]["match_manifest"] = False
    params["fix_labels"]["decisions"] = "review/decisions.csv"
    project.mkdir()
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    generate(project / "data" / "raw", **TREE)
    _run(project, (ingest, "ingest"), (fix_labels, "fix_labels"), (subsample, "subsample"))
    return project


def _decide(run_a: Path, dest: Path, lines: list[str]) -> Path:
    shutil.copytree(run_a, dest)
    (dest / "review").mkdir(exist_ok=True)
    (dest / "review" / "decisions.csv").write_text(",".join(COLUMNS) + "\n" + "\n".join(lines) + "\n")
    _run(dest, (fix_labels, "fix_labels"), (subsample, "subsample"))
    return dest


def _targets(run_a: Path) -> dict:
    """Three curated object-frames of different objects, and a track of its own."""
    objects = pl.read_parquet(run_a / "data" / "curated" / "objects.parquet").sort("part", "flight_id", "object_id",
                                                                                   "frame")
    tracks = objects.group_by("part", "flight_id", "object_id", maintain_order=True).agg(pl.col("frame"))
    assert tracks.height >= 4
    picks = [t for t in tracks.iter_rows(named=True)]
    return {"class": picks[0], "range": next(t for t in picks if objects.filter(
        (pl.col("object_id") == t["object_id"]) & (pl.col("flight_id") == t["flight_id"])
        & pl.col("range_m").is_not_null()).height), "drop": picks[-1], "objects": objects}


def test_a_decision_round_trip_shows_exactly_the_decided_labels(run_a, tmp_path):
    t = _targets(run_a)
    c, r, d = t["class"], t["range"], t["drop"]
    lines = [f"{c['part']},{c['flight_id']},{c['frame'][1]},{c['object_id']},set_class,,Flock,looks like a flock,ann",
             f"{r['part']},{r['flight_id']},{r['frame'][2]},{r['object_id']},set_range,,123.4,GPS says so,ann",
             f"{d['part']},{d['flight_id']},,{d['object_id']},drop_object,,,a cloud,bo"]
    run_b = _decide(run_a, tmp_path / "b", lines)
    a, b = read_side(str(run_a)), read_side(str(run_b))
    rows = diff_sides(a, b)
    by_key = {(x["flight_id"], x["frame"], x["object_id"]): x for x in rows}
    set_class = by_key[(c["flight_id"], c["frame"][1], c["object_id"])]
    assert set_class["change"] == "changed" and set(set_class["fields"]) == {"class"}
    assert set_class["fields"]["class"]["after"] == "Flock"
    assert [(x["rule"], x["decision_line"]) for x in set_class["causes"]] == [("review:set_class", 2)]
    assert set_class["causes"][0]["decision"] == lines[0]
    set_range = by_key[(r["flight_id"], r["frame"][2], r["object_id"])]
    assert set_range["fields"]["range_m"]["after"] == 123.4 and "review:set_range" in {
        x["rule"] for x in set_range["causes"]}
    dropped = [x for x in rows if x["object_id"] == d["object_id"] and x["flight_id"] == d["flight_id"]]
    assert {x["frame"] for x in dropped} == set(d["frame"]) and {x["change"] for x in dropped} == {"removed"}
    assert all(x["causes"][0]["rule"] == "review:drop_object" and x["causes"][0]["decision_line"] == 4 for x in dropped)
    # nothing else changed
    assert len(rows) == 2 + len(d["frame"])
    s = summary(rows)
    assert s["by_change"] == {"changed": 2, "removed": len(d["frame"])}
    assert s["by_field"] == {"class": 1, "range_m": 1}
    assert s["by_cause"] == {"review:drop_object": len(d["frame"]), "review:set_class": 1, "review:set_range": 1}
    md = to_markdown(a, b, rows)
    assert f"| {c['object_id']} | changed | class |" in md and "decisions line 2" in md and str(tmp_path) in md
    # the reverse diff names the same decisions as no longer applied
    back = diff_sides(b, a)
    assert {x["change"] for x in back} == {"changed", "added"}
    assert all(cause["side"] == "a" for x in back for cause in x["causes"])


def test_the_cli_writes_markdown_and_json(run_a, tmp_path, capsys):
    t = _targets(run_a)
    c = t["class"]
    run_b = _decide(run_a, tmp_path / "b", [
        f"{c['part']},{c['flight_id']},,{c['object_id']},set_class,,Airborne,unknown object,ann"])
    capsys.readouterr()
    assert cli(["diff", str(run_a), str(run_b), "--format", "json", "--out", str(tmp_path / "d.json")]) == 0
    data = json.loads((tmp_path / "d.json").read_text())
    assert data["summary"]["by_change"] == {"changed": len(c["frame"])} and data["a"] == str(run_a)
    assert cli(["diff", str(run_a), str(run_b), "--limit", "1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# Curated labels:") and f"{len(c['frame']) - 1} more row(s) not shown" in out
    assert cli(["diff", str(run_a), str(tmp_path / "nowhere-rev")]) == 2
    assert "nowhere-rev" in capsys.readouterr().err


def test_a_folder_without_curated_labels_is_one_clear_error(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(AOTFormatError, match="no curated objects"):
        read_side(str(tmp_path / "empty"))


@pytest.mark.slow
def test_two_git_revisions_through_dvc(run_a, tmp_path):
    """A DVC project whose curated folder is DVC-tracked: each side read with dvc.api at its git revision."""
    import sys

    repo = tmp_path / "repo"
    dvc = [sys.executable, "-m", "dvc"]
    shutil.copytree(run_a / "data" / "curated", repo / "data" / "curated")
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@example.com"]
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run([*dvc, "init", "-q"], cwd=repo, check=True)
    subprocess.run([*dvc, "add", "-q", "data/curated"], cwd=repo, check=True)
    subprocess.run([*git, "add", "-A"], cwd=repo, check=True)
    subprocess.run([*git, "commit", "-qm", "a"], cwd=repo, check=True)
    objects = pl.read_parquet(repo / "data" / "curated" / "objects.parquet")
    first = objects.row(0, named=True)
    objects.with_columns(pl.when((pl.col("frame") == first["frame"]) & (pl.col("object_id") == first["object_id"])
                                 & (pl.col("flight_id") == first["flight_id"])).then(pl.lit("Drone"))
                         .otherwise(pl.col("class")).alias("class")).write_parquet(
        repo / "data" / "curated" / "objects.parquet")
    subprocess.run([*dvc, "add", "-q", "data/curated"], cwd=repo, check=True)
    subprocess.run([*git, "add", "-A"], cwd=repo, check=True)
    subprocess.run([*git, "commit", "-qm", "b"], cwd=repo, check=True)
    rows = diff_sides(read_side("HEAD~1", repo=repo), read_side("HEAD", repo=repo))
    assert [(x["object_id"], x["frame"], x["fields"]["class"]["after"]) for x in rows] == [
        (first["object_id"], first["frame"], "Drone")]
    assert rows[0]["causes"] == []      # no audit explains it: an upstream change
    with pytest.raises(AOTFormatError, match="revision 'no-such-rev'"):
        read_side("no-such-rev", repo=repo)
