"""End to end: the whole DVC pipeline on the smoke profile in a scratch copy (what `make smoke` runs).

Every check compares one output with another or with the params (counts that must add up, keys that must hold
numbers in range, one row per variant), so that a stage writing nonsense fails here.
"""

from __future__ import annotations

import csv
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import polars as pl
import pyarrow.parquet as pq
import pytest
import yaml

from tests.accounting import check_curation_accounting
from tests.smoke import copy_finished_run, run_smoke, smoke_env
from tests.stage_cmds import dvc_argv

pytestmark = pytest.mark.slow

SPLITS = ("train", "val", "test")


@pytest.fixture(scope="module")
def smoke_repo(tmp_path_factory):
    return run_smoke(tmp_path_factory.mktemp("smoke") / "repo")


@pytest.fixture(scope="module")
def params(smoke_repo):
    return yaml.safe_load((smoke_repo / "params.yaml").read_text())


def _json(repo: Path, rel: str) -> dict:
    return json.loads((repo / rel).read_text())


def _dvc(repo: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvc", *args], cwd=repo, capture_output=True, text=True, check=True,
                          env=smoke_env(repo))


def _status(repo: Path) -> dict:
    return json.loads(_dvc(repo, "status", "--json").stdout or "{}")


def _fraction(value, name: str, where: str) -> None:
    assert isinstance(value, (int, float)) and not isinstance(value, bool), f"{where}: {name} = {value!r}"
    assert 0.0 <= value <= 1.0, f"{where}: {name} = {value} outside [0, 1]"


def test_dvc_is_up_to_date_and_a_second_repro_runs_nothing(smoke_repo):
    assert _status(smoke_repo) == {}
    run = _dvc(smoke_repo, "repro")
    assert "Running stage" not in run.stdout + run.stderr, run.stdout + run.stderr
    assert _status(smoke_repo) == {}


# One file of each layer: curation and evaluation (the bins), a report-only module, the depth heads, the page.
EDITED = ("pipeline/depthbins.py", "pipeline/reporting/report.py", "models/depth/encodings.py",
          "pipeline/review/page.js")


@pytest.mark.parametrize("rel", EDITED)
def test_an_edit_reruns_exactly_the_stages_that_run_the_file_and_dvc_status_names_it(smoke_repo, rel):
    from pipeline.core.code_deps import closure_files
    from tests.test_dvc_deps import project_stages, stage_module

    stages, _ = project_stages(smoke_repo)
    expected = {s.name for s in stages if s.name != "code_deps" and rel in closure_files(smoke_repo, stage_module(s))}
    assert expected, f"no stage runs {rel}"
    path = smoke_repo / rel
    original = path.read_bytes()
    try:
        path.write_bytes(original + b"\n// an edit\n" if rel.endswith(".js") else original + b"\n# an edit\n")
        before = _status(smoke_repo)
        # dvc status names the edited file, on the one stage that depends on the code itself
        assert set(before) == {"code_deps"}, sorted(before)
        assert {"changed deps": {rel: "modified"}} in before["code_deps"], before
        _dvc(smoke_repo, "repro", "-s", "code_deps")
        stale = set(_status(smoke_repo))
    finally:
        path.write_bytes(original)
        _dvc(smoke_repo, "repro", "-s", "code_deps")
    assert stale == expected, (f"{rel}: stale but not running it {sorted(stale - expected)}; running it but not "
                               f"stale {sorted(expected - stale)}")
    assert _status(smoke_repo) == {}


def test_ingest_accounts_for_every_record(smoke_repo):
    m = _json(smoke_repo, "data/interim/ingest_metrics.json")
    assert m["records_in"] > 0 and m["objects"] > 0 and m["frames"] > 0
    assert m["records_in"] == m["records_out"] + m["rejects"] + m["not_selected"] + m["not_downloaded"]
    assert m["objects"] == pq.read_metadata(smoke_repo / "data/interim/objects.parquet").num_rows
    assert m["frames"] == pq.read_metadata(smoke_repo / "data/interim/frames.parquet").num_rows
    assert m["rejects"] == pq.read_metadata(smoke_repo / "data/interim/rejects.parquet").num_rows
    assert m["rejects"] == sum(m["rejects_by_reason"].values())
    assert m["flights"] > 0 and m["flights"] + m["flights_not_selected"] == m["flights_in_files"]


def test_label_fixes_and_subsampling_keep_the_counts(smoke_repo, params):
    fixes = _json(smoke_repo, "data/curated/fix_labels_metrics.json")
    interim_objects = pq.read_metadata(smoke_repo / "data/interim/objects.parquet").num_rows
    assert fixes["objects"] == interim_objects   # rules fix or flag, they never drop an object
    assert fixes["audit_rows"] == pq.read_metadata(smoke_repo / "data/curated/label_fixes.parquet").num_rows
    assert fixes["fixed"] + fixes["flagged"] == fixes["audit_rows"] == sum(fixes["by_rule"].values())

    sub = _json(smoke_repo, "data/curated/subsample_metrics.json")
    frames = pl.read_parquet(smoke_repo / "data/curated/frames.parquet")
    assert sub["frames_in"] == pq.read_metadata(smoke_repo / "data/interim/frames.parquet").num_rows
    assert sub["objects_in"] == fixes["objects"]
    assert sub["frames_kept"] == frames.height > 0
    assert sub["objects_kept"] == pq.read_metadata(smoke_repo / "data/curated/objects.parquet").num_rows
    keep, phase = params["subsample"]["keep_every"], params["subsample"]["phase"]
    assert (frames["frame"] % keep == phase).all()


def test_splits_cover_every_flight_and_the_shards_every_frame(smoke_repo):
    splits = pl.read_csv(smoke_repo / "data/curated/splits.csv", schema_overrides={"flight_id": pl.String})
    assert splits.columns == ["part", "flight_id", "split"]
    assert set(splits["split"]) == set(SPLITS)
    frames = pl.read_parquet(smoke_repo / "data/curated/frames.parquet").join(
        splits, on=["part", "flight_id"], how="left")
    assert frames["split"].null_count() == 0, "a curated flight has no split"
    shard = _json(smoke_repo, "results/metrics/shard.json")
    for split in SPLITS:
        m, manifest = shard["splits"][split], _json(smoke_repo, f"data/shards/{split}/manifest.json")
        curated = int((frames["split"] == split).sum())
        assert m["samples"] > 0 and m["samples"] + m["quarantined"] == curated, split
        assert m["samples"] == manifest["samples"] and m["shards"] == len(manifest["shards"]) >= 1
        assert m["quarantined"] == len(manifest["quarantined"]) == sum(m["quarantined_by_reason"].values())
    assert shard["total"]["samples"] == sum(shard["splits"][s]["samples"] for s in SPLITS)


def _runs(params) -> list[tuple[str, dict, str]]:
    """(variant, its registry entry, its seed folder) of every training of the run: variants x seeds."""
    return [(name, spec, f"{name}/seed{s}") for name, spec in params["variants"].items() for s in params["seeds"]]


def test_every_variant_is_trained_predicted_and_evaluated(smoke_repo, params):
    variants = params["variants"]
    assert len(variants) == 16 and next(iter(variants)) == "2d_only" and len(params["seeds"]) >= 2
    test_samples = _json(smoke_repo, "data/shards/test/manifest.json")["samples"]
    interpolated = set(params["evaluate"]["interpolate_variants"])
    for name, spec, run in _runs(params):
        where = f"results/metrics/{run}.json"
        summary = _json(smoke_repo, f"results/checkpoints/{run}/train_summary.json")
        epochs = (spec.get("train") or {}).get("epochs", params["train"]["epochs"])
        assert summary["epochs_done"] == epochs and len(summary["history"]) == epochs, name
        assert all(math.isfinite(epoch["total"]) for epoch in summary["history"]), f"{name}: a non-finite loss"
        curve = _json(smoke_repo, f"results/curves/{run}/metrics.json")   # dvclive: the last epoch's values
        assert curve["step"] == epochs and curve["train"]["loss"]["total"] == summary["history"][-1]["total"]
        _fraction(curve["val"]["map"], "val/map", f"results/curves/{run}")
        assert ("fitness" in curve["val"]) == (spec["depth"] is not None), run
        preds = pq.read_table(smoke_repo / "results/predictions" / run / "test.parquet")
        assert preds.column_names[:3] == ["key", "x", "y"]
        m = _json(smoke_repo, where)
        assert m["variant"] == name and m["split"] == params["evaluate"]["split"]
        assert m["frames"] == test_samples, f"{where}: evaluated frames differ from the predicted ones"
        assert m["detections"] == preds.num_rows, where
        assert 0 < m["objects_with_range"] <= m["objects"], where
        for key in ("map", "map50"):
            _fraction(m[key], key, where)
        if spec["depth"] is None:
            assert m["fitness"] is None and m["male"] is None, f"{where}: a 2D-only model has no depth scores"
        else:
            for key in ("fitness", "mf1_od", "mf1_de"):
                _fraction(m[key], key, where)
            assert m["male_pairs"] >= 0 and (m["male"] is None) == (m["male_pairs"] == 0)
            if m["male"] is not None:   # the constant predictor is scored on the same matched objects
                assert m["male"] >= 0.0 and m["constant_range_m"] > 0 and m["male_constant"] >= 0.0, where
        if name in interpolated:
            assert set(m["interpolation"]) == set(params["evaluate"]["interpolations"]), where
            for fn, r in m["interpolation"].items():
                _fraction(r["fitness"], f"interpolation.{fn}.fitness", where)
        else:
            assert "interpolation" not in m, where


def test_dvc_sees_the_detectors_curves_and_every_variants_metrics(smoke_repo, params):
    # the detectors' curves (epochs) are DVC metrics and plots; a head's one-epoch curve is a file of train@<variant>
    # (the learning-curve figure of the tables stage draws both), its test metrics are evaluate@<variant>'s
    metrics = json.loads(_dvc(smoke_repo, "metrics", "show", "--json").stdout)
    files = {f for rev in metrics.values() for f in rev["data"]}
    assert {f"results/curves/2d_only/seed{s}/metrics.json" for s in params["seeds"]} <= files
    assert {f"results/metrics/{run}.json" for _, _, run in _runs(params)} <= files
    plots = json.loads(_dvc(smoke_repo, "plots", "show", "--json", "--split").stdout)
    assert not plots.get("errors"), plots["errors"]
    for s in params["seeds"]:
        assert f"results/curves/2d_only/seed{s}/plots/metrics/val/map.tsv" in plots["data"], s


def test_curation_outputs_account_for_every_record(smoke_repo):
    counts = check_curation_accounting(smoke_repo)  # in = out + rejects + ..., stage by stage (tests/accounting.py)
    assert counts["samples"] > 0
    splits = (smoke_repo / "data/curated/splits.csv").read_text().splitlines()
    assert splits[0] == "part,flight_id,split"
    assert {line.rsplit(",", 1)[1] for line in splits[1:]} == {"train", "val", "test"}


def test_every_runtime_row_is_timed(smoke_repo, params):
    for row, spec in params["runtime"]["models"].items():
        r = _json(smoke_repo, f"results/runtime/{row}.json")
        assert r["name"] == row and r["variant"] == spec["variant"] and r["interpolation"] == spec["interpolation"]
        assert r["runs"] == params["runtime"]["runs"] and r["rounds"] == params["runtime"]["rounds"]
        assert r["input_size"] == params["train"]["input_size"]
        assert r["inference_ms_spread"][0] <= r["inference_ms"] <= r["inference_ms_spread"][1]
        assert r["inference_ms"] > 0 and r["postprocess_ms"] > 0 and r["parameters"] > 5_000_000
        assert isinstance(r["device"], str) and r["device"] and r["precision"] in ("fp32", "fp16", "bf16")


def test_the_tables_hold_every_variant_with_its_metrics(smoke_repo, params):
    for folder, stem in (("tables", "00_results"), ("tables", "01_results_interpolation"),
                         ("runtime_table", "02_performance")):     # table 02 is measured: stage runtime's
        for ext in ("tex", "md", "csv"):
            assert (smoke_repo / "results" / folder / f"{stem}.{ext}").stat().st_size > 0
    assert not (smoke_repo / "results/tables/02_performance.csv").exists()
    with open(smoke_repo / "results/tables/00_results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["variant"] for r in rows) == sorted(params["variants"])
    for row in rows:   # each figure is the mean over the seeds of the per-seed metrics
        per_seed = [_json(smoke_repo, f"results/metrics/{row['variant']}/seed{s}.json") for s in params["seeds"]]
        mean_map = sum(m["map"] for m in per_seed) / len(per_seed)
        assert float(row["map_percent"]) == pytest.approx(100 * mean_map, abs=0.051), row
        if any(m["fitness"] is None for m in per_seed):
            assert row["fitness_percent"] == "", row
        else:
            mean_fit = sum(m["fitness"] for m in per_seed) / len(per_seed)
            assert float(row["fitness_percent"]) == pytest.approx(100 * mean_fit, abs=0.051), row
    with open(smoke_repo / "results/runtime_table/02_performance.csv", newline="") as fh:
        perf = list(csv.DictReader(fh))
    assert len(perf) == len(params["runtime"]["models"]) and all(float(r["inference_ms"]) > 0 for r in perf)

    report = (smoke_repo / "results/REPORT.md").read_text()
    assert "synthetic" in report and f"seed {params['download']['synthetic']['seed']}" in report
    for stem in ("00_results", "01_results_interpolation"):   # the report shows the tables
        assert (smoke_repo / "results/tables" / f"{stem}.md").read_text().strip() in report, stem
    # ... but no measured millisecond: table 02 and the runtime claim are in RUNTIME.md, which it links
    runtime_md = (smoke_repo / "results/RUNTIME.md").read_text()
    assert (smoke_repo / "results/runtime_table/02_performance.md").read_text().strip() in runtime_md
    assert "](RUNTIME.md)" in report and " ms" not in report and "results/runtime/2d_only.json" not in report
    assert "A depth head costs about 4 ms of inference" in runtime_md
    assert all(f"`results/runtime/{row}.json`" in runtime_md for row in params["runtime"]["models"])
    for fig in ("01_class_data.dat", "02_depth_data.dat", "01_class_histograms.png", "02_depth_histograms.png"):
        assert (smoke_repo / "results/figures" / fig).stat().st_size > 0
        assert fig.endswith(".dat") or f"figures/{fig}" in report


def test_the_new_outputs_of_the_run_exist_and_agree_with_the_data(smoke_repo):
    # the exports, the dataset metadata, the suspects queue and the review page are part of `dvc repro`
    for split in SPLITS:
        coco = _json(smoke_repo, f"data/exports/coco/{split}.json")
        assert len(coco["images"]) == int((pl.read_csv(smoke_repo / "data/curated/splits.csv",
                                                        schema_overrides={"flight_id": pl.String})
                                           .join(pl.read_parquet(smoke_repo / "data/curated/frames.parquet"),
                                                 on=["part", "flight_id"])["split"] == split).sum())
    croissant = _json(smoke_repo, "data/shards/croissant.json")
    assert croissant["conformsTo"].endswith("croissant/1.1") or "1.1" in str(croissant["conformsTo"])
    assert (smoke_repo / "data/shards/README.md").read_text().startswith("---\n")
    queue = pl.read_parquet(smoke_repo / "results/review/suspects.parquet")
    assert queue["rank"].to_list() == list(range(1, queue.height + 1))
    assert (smoke_repo / "results/review/suspects.md").stat().st_size > 0
    assert "<html" in (smoke_repo / "results/review/page/index.html").read_text()[:500].lower()


def _snapshot(repo: Path) -> dict[str, bytes]:
    out = {}
    for folder in ("data/curated", "data/shards", "results/figures"):
        for path in sorted((repo / folder).rglob("*")):
            if path.is_file():
                out[path.relative_to(repo).as_posix()] = path.read_bytes()
    out["results/datasheet.md"] = (repo / "results/datasheet.md").read_bytes()
    return out


def _without(table: pl.DataFrame, key: dict) -> pl.DataFrame:
    match = pl.lit(True)
    for column, value in key.items():
        match = match & (pl.col(column) == value)
    return table.filter(~match)


def test_a_decision_on_a_suspect_changes_exactly_that_object(smoke_repo, tmp_path):
    """The review round trip: a suspect from the queue, its decision appended to review/decisions.csv, `dvc repro`:
    that object (and only it) changes in the curated tables and the shards, the audit shows the decision, every
    other byte is identical, and the histograms and splits regenerate deterministically.

    The smoke data is clean once the default's rules ran (its queue is empty), so the copy runs the paper's rule
    for glitch runs (`glitch_runs: flag`: only the sub-10 m ranges go) and the model-free queue then finds the
    glitch ranges left in, as a reviewer of the paper's data would."""
    repo = copy_finished_run(smoke_repo, tmp_path / "repo")
    params_file = repo / "params.yaml"
    params_file.write_text(params_file.read_text().replace("glitch_runs: drop_range", "glitch_runs: flag"))
    _dvc(repo, "repro", "histograms")
    subprocess.run([sys.executable, "-m", "stages.suspects", *dvc_argv("suspects", "--physics-only")], cwd=repo,
                   check=True, capture_output=True, text=True, env=smoke_env(repo))
    queue = pl.read_parquet(repo / "results/review/suspects.parquet")
    curated = pl.read_parquet(repo / "data/curated/objects.parquet")
    candidates = queue.filter(pl.col("frame").is_not_null()
                              & pl.col("suggested_action").is_in(["set_range", "remove_range", "set_class"]))
    if candidates.height:
        pick = candidates.row(0, named=True)
    else:
        # The default's short flights make a glitch run most of its track, so the rolling median of range_outlier
        # is itself bogus and the queue stays empty; the rule's own flag rows are then what a reviewer decides on
        keys = ["part", "flight_id", "frame", "object_id"]
        ranged = curated.filter(pl.col("range_m").is_not_null()).select(keys)
        flags = pl.read_parquet(repo / "data/curated/label_fixes.parquet").filter(
            (pl.col("rule") == "glitch_run") & pl.col("frame").is_not_null()).join(
            ranged, on=keys, how="semi").sort(keys)
        assert flags.height, "neither the queue nor the audit holds a per-frame label to decide on"
        row = flags.row(0, named=True)
        pick = {**{k: row[k] for k in ("part", "flight_id", "frame", "object_id")},
                "suggested_action": "remove_range", "suggested_value": None, "check": "glitch_run flag"}
    key = {"part": pick["part"], "flight_id": pick["flight_id"], "frame": pick["frame"],
           "object_id": pick["object_id"]}
    assert _without(curated, key).height == curated.height - 1, "the suspect is not one curated object"
    value = pick["suggested_value"] or ""
    decisions = repo / "review/decisions.csv"
    with decisions.open("a", encoding="utf-8") as fh:
        fh.write(f"{pick['part']},{pick['flight_id']},{pick['frame']},{pick['object_id']},{pick['suggested_action']},,"
                 f"{value},from the suspects queue ({pick['check']}),e2e\n")
    before = _snapshot(repo)
    _dvc(repo, "repro", "histograms")
    after = _snapshot(repo)

    objects_after = pl.read_parquet(repo / "data/curated/objects.parquet")
    assert _without(objects_after, key).equals(_without(curated, key))    # every other object identical
    changed = objects_after.filter(*(pl.col(c) == v for c, v in key.items())).row(0, named=True)
    field = {"set_range": "range_m", "remove_range": "range_m", "set_class": "class"}[pick["suggested_action"]]
    expected = (None if pick["suggested_action"] == "remove_range" else
                float(value) if field == "range_m" else value)
    assert changed[field] == expected
    fixes = pl.read_parquet(repo / "data/curated/label_fixes.parquet")
    review = fixes.filter(pl.col("rule") == f"review:{pick['suggested_action']}")
    assert review.height == 1 and review["reviewer"].to_list() == ["e2e"]
    assert before["data/curated/frames.parquet"] == after["data/curated/frames.parquet"]
    assert before["data/curated/splits.csv"] == after["data/curated/splits.csv"]

    split = pl.read_csv(repo / "data/curated/splits.csv", schema_overrides={"flight_id": pl.String}).filter(
        (pl.col("part") == pick["part"]) & (pl.col("flight_id") == pick["flight_id"]))["split"].item()
    differs = sorted(rel for rel in before if before[rel] != after.get(rel))
    assert set(after) == set(before)
    shard_files = [rel for rel in differs if rel.startswith("data/shards/")]
    assert all(rel.startswith(f"data/shards/{split}/") or rel.endswith(("croissant.json", "README.md"))
               for rel in shard_files), shard_files                   # only the decided object's split changed
    exploded = lambda data: pl.read_parquet(io.BytesIO(data)).explode("objects").unnest("objects")  # noqa: E731
    for rel in (r for r in shard_files if r.endswith(".parquet")):
        old, new = exploded(before[rel]), exploded(after[rel])
        assert _without(new, key).equals(_without(old, key)), rel         # the shard's other objects identical
        row = new.filter(*(pl.col(c) == v for c, v in key.items()))
        if row.height:
            assert row[field].to_list() == [expected], rel
    audit = subprocess.run([sys.executable, "-m", "pipeline.cli", "audit", "--decisions"], cwd=repo,
                           capture_output=True, text=True, check=True, env=smoke_env(repo))
    assert "e2e" in audit.stdout and pick["object_id"] in audit.stdout

    _dvc(repo, "repro", "-f", "-s", "split", "shard", "histograms")     # regenerated: the same bytes again
    assert _snapshot(repo) == after
