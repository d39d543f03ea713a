"""The benches' table rows from fixed figures: each target's verdict, and which readings count as a calibration."""

from __future__ import annotations

import argparse

import pytest

from bench import bench_coverage, bench_decode, bench_download, bench_ingest, bench_reference, bench_shards
from bench.record import x


def ingest_report(speedup: float, memory: float) -> dict:
    return {"input_mib": 434.0, "entities": 1_600_000, "workers": 2, "ingest_mib_per_s": 59.3, "ingest_seconds": 7.2,
            "ingest_peak_rss_mib": 213.0, "official_mib_per_s": 11.2, "official_seconds": 38.5,
            "official_peak_rss_mib": 3325.0, "speedup_wall": speedup, "speedup_cpu": 4.1, "memory_ratio": memory}


@pytest.mark.parametrize("speedup, memory, met", [(5.3, 0.06, True), (4.9, 0.06, False), (5.3, 0.6, False)])
def test_ingest_meets_its_target_only_with_both_speed_and_memory(speedup, memory, met):
    (row,) = bench_ingest.rows(ingest_report(speedup, memory))
    assert row.met is met and row.target == ">= 5x faster at <= 0.5x memory"
    assert row.ratio.startswith(f"{x(speedup)} faster")


def test_shards_against_cp_and_shardwriter_and_the_workers_without_a_target():
    report = {"samples": 589, "image_bytes": 47_000_000, "best_s": {"ours": 0.12, "cp": 0.1, "sha256 alone": 0.05,
                                                                    "wds.ShardWriter": 0.2, "ours, 2 workers": 0.3},
              "ours_vs_cp": 1.2, "ours_vs_shardwriter": 0.6, "sha256_alone_vs_cp": 0.5,
              "speedup_by_workers": {2: 0.4}}
    rows = bench_shards.rows(report, argparse.Namespace(images="synthetic", repeats=5))
    assert [r.met for r in rows] == [True, True, None, None]
    assert rows[0].ratio == "1.20x cp" and rows[3].ratio == "0.40x the 1-worker speed"


def test_download_is_met_where_ours_takes_no_longer_than_the_starter_kit():
    results = [{"approach": a, "run": run, "seconds": s, "files_per_s": 300 / s, "MB_per_s": 80 / s}
               for a, run, s in (("starter kit (download_file)", "fresh", 2.0), ("aotdepth download", "fresh", 2.5),
                                 ("starter kit (download_file)", "re-run", 2.0), ("aotdepth download", "re-run", 0.2))]
    fresh, rerun = bench_download.rows(results, argparse.Namespace(files=300, size_kb=256, workers=8))
    assert (fresh.met, fresh.ratio) == (False, "0.80x") and (rerun.met, rerun.ratio) == (True, "10.0x")


def test_decode_expects_near_linear_growth_only_where_the_workers_have_cores(monkeypatch):
    monkeypatch.setattr(bench_decode.os, "cpu_count", lambda: 2)
    rows = bench_decode.rows({0: 1.0, 1: 1.1, 2: 1.9, 4: 3.0}, "decoding")
    assert [r.met for r in rows] == [None, True, None]          # 2 >= 0.8 x 2 x 1.1; 4 workers on 2 cores: no target
    rows = bench_decode.rows({0: 1.0, 1: 1.1, 2: 1.5}, "decoding")
    assert rows[1].met is False and rows[1].target == ">= 1.6x one worker"


def test_coverage_allows_two_binomial_standard_errors():
    assert bench_coverage._within({"rate": 0.92, "n": 200}, 0.95, "both")        # se 1.54 pp: within 3.1 pp
    assert not bench_coverage._within({"rate": 0.91, "n": 200}, 0.95, "both")
    assert bench_coverage._within({"rate": 0.08, "n": 200}, 0.05, "at most")
    assert not bench_coverage._within({"rate": 0.09, "n": 200}, 0.05, "at most")
    assert bench_coverage._within({"rate": 0.0, "n": 200}, 0.05, "at most")


def test_only_the_reference_at_the_cpu_defaults_settings_is_a_calibration_reading():
    r = {"bare": {"reference": 6.1}}
    args = argparse.Namespace(batch=8, size=320, threads=None)
    assert bench_reference.calibration(r, args) == [6.1]
    for change in ({"batch": 2}, {"size": 64}, {"threads": 1}):
        assert bench_reference.calibration(r, argparse.Namespace(**{**vars(args), **change})) == []
