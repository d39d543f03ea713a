"""End to end: the whole DVC pipeline on the smoke profile in a scratch copy (what `make smoke` runs)."""

from __future__ import annotations

import json
import subprocess
import sys

import pyarrow.parquet as pq
import pytest
import yaml

from tests.accounting import check_curation_accounting
from tests.smoke import run_smoke

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def smoke_repo(tmp_path_factory):
    return run_smoke(tmp_path_factory.mktemp("smoke") / "repo")


def test_every_stage_ran_and_dvc_is_up_to_date(smoke_repo):
    status = subprocess.run([sys.executable, "-m", "dvc", "status", "--json"], cwd=smoke_repo,
                            capture_output=True, text=True, check=True)
    assert json.loads(status.stdout or "{}") == {}


def test_every_variant_is_trained_predicted_and_evaluated(smoke_repo):
    variants = yaml.safe_load((smoke_repo / "params.yaml").read_text())["variants"]
    assert len(variants) == 16 and next(iter(variants)) == "2d_only"
    for name in variants:
        assert (smoke_repo / "results/checkpoints" / name / "last.pt").is_file()
        test_preds = pq.read_table(smoke_repo / "results/predictions" / name / "test.parquet")
        assert test_preds.column_names[:3] == ["key", "x", "y"]
        metrics = json.loads((smoke_repo / "results/metrics" / f"{name}.json").read_text())
        assert "map" in json.dumps(metrics).lower()


def test_curation_outputs_account_for_every_record(smoke_repo):
    counts = check_curation_accounting(smoke_repo)  # in = out + rejects + ..., stage by stage (tests/accounting.py)
    assert counts["samples"] > 0
    splits = (smoke_repo / "data/curated/splits.csv").read_text().splitlines()
    assert splits[0] == "part,flight_id,split"
    assert {line.rsplit(",", 1)[1] for line in splits[1:]} == {"train", "val", "test"}


def test_tables_and_report_are_written(smoke_repo):
    for stem in ("00_results", "01_results_interpolation", "02_performance"):
        for ext in ("tex", "md", "csv"):
            assert (smoke_repo / "results/tables" / f"{stem}.{ext}").stat().st_size > 0
    report = (smoke_repo / "results/REPORT.md").read_text()
    assert "Fitness" in report and "synthetic" in report
    for fig in ("01_class_data.dat", "02_depth_data.dat", "01_class_histograms.png", "02_depth_histograms.png"):
        assert (smoke_repo / "results/figures" / fig).is_file()
