"""bench.report and bench.record: docs/BENCHMARKS.md's table from small fake records (the header, the sitting
check, the order and the cells), one-line errors for bad records, the page kept in step with the committed records."""

from __future__ import annotations

import json
import subprocess
from dataclasses import asdict
from pathlib import Path

import pytest

from bench import record, report
from bench.record import Row

MACHINE = {"cpu": "Test CPU 9000", "cores": 2, "torch": "2.13.0+cpu", "torch_threads": 2}
OTHER = {"cpu": "Other CPU 1", "cores": 8, "torch": "2.12.0+cpu", "torch_threads": 8}


def fake(bench: str, rows: list[Row], *, sitting: str = "S1", started: str = "2025-03-04T10:00:00Z",
         finished: str = "2025-03-04T10:05:00Z", machine: dict = MACHINE, calibration=(), command: str | None = None):
    return {"bench": bench, "command": command or f"python -m bench.{bench}", "sitting": sitting, "started": started,
            "finished": finished, "machine": dict(machine), "load": [0.1, 0.2], "rows": [asdict(r) for r in rows],
            "calibration": list(calibration), "figures": None}


def save(folder: Path, records: dict[str, dict]) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    for name, rec in records.items():
        (folder / name).write_text(json.dumps(rec), encoding="utf-8")
    return sorted(folder.glob("*.json"))


def sitting_records() -> dict[str, dict]:
    return {
        "bench_reference.json": fake("bench_reference", [Row("bare step", "6.50 images/s", "6.00 images/s", "1.08x")],
                                     calibration=[6.0], started="2025-03-04T10:00:00Z"),
        "calibration.json": fake("calibration", [Row("reference calibration", "median 5.50 images/s")],
                                 calibration=[5.0, 7.0, 5.5], started="2025-03-04T10:20:00Z",
                                 finished="2025-03-04T10:30:00Z"),
        "a_shards.json": fake("bench_shards", [Row("shard writing", "0.10 s", "`cp` 0.05 s", "2.00x", "<= 1.5x cp",
                                                   False),
                                               Row("shard writing | vs ShardWriter", "0.10 s", "0.20 s", "0.50x",
                                                   "<= 1x", True)],
                              command="python -m bench.bench_shards --repeats 1"),
        "z_ingest.json": fake("bench_ingest", [Row("ingest", "59 MiB/s", "11 MiB/s", "5.3x", ">= 5x", True)]),
    }


def test_the_header_names_the_sittings_machine_dates_and_calibration_median(tmp_path):
    block = report.render(report.load_all(save(tmp_path, sitting_records())))
    assert ("**The sitting**: Test CPU 9000, 2 cores, torch 2.13.0+cpu on 2 torch thread(s); "
            "2025-03-04 10:00 to 10:30 UTC.") in block
    # the median of every reading of the sitting: 6.0 (bench_reference) and 5.0, 7.0, 5.5 (calibration)
    assert "a median **5.75 images/s** of 4 reading(s) in this sitting (6.00, 5.00, 7.00, 5.50; " \
           "from bench_reference, calibration)" in block
    assert "another sitting" not in block


def test_the_rows_follow_make_bench_order_with_the_command_on_a_benchs_first_row(tmp_path):
    block = report.render(report.load_all(save(tmp_path, sitting_records())))
    table = [ln for ln in block.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert [ln.split(" | ")[0] for ln in table] == [
        "| ingest, `python -m bench.bench_ingest`",
        "| shard writing, `python -m bench.bench_shards --repeats 1`",
        "| shard writing \\| vs ShardWriter",          # a | in a cell is escaped; the command only once
        "| bare step, `python -m bench.bench_reference`",
        "| reference calibration, `python -m bench.calibration`"]
    assert table[1].endswith("| <= 1.5x cp | **missed** |") and table[2].endswith("| <= 1x | met |")
    assert table[3].endswith("| 1.08x | — | — |")


def test_a_record_of_another_sitting_or_machine_says_so_beside_its_number_and_its_readings_do_not_count(tmp_path):
    records = sitting_records()
    records["bench_fitness.json"] = fake("bench_fitness", [Row("Fitness grid", "0.08 s", target="<= 2 s", met=True)],
                                         sitting="S0", started="2025-01-02T09:00:00Z",
                                         finished="2025-01-02T09:01:00Z")
    records["bench_gpu.json"] = fake("bench_gpu", [Row("train loop", "40.1 images/s")], sitting="G",
                                     started="2025-02-01T08:00:00Z", finished="2025-02-01T08:10:00Z",
                                     machine={**OTHER, "gpu": "Some GPU"})
    records["bench_decode.json"] = fake("bench_decode", [Row("decode", "3.00 images/s")], machine=OTHER)  # same id
    block = report.render(report.load_all(save(tmp_path, records)))
    rows = {ln.split(" | ")[0]: ln for ln in block.splitlines() if ln.startswith("| ")}
    assert "| 0.08 s *(another sitting: 2025-01-02, the same machine)* |" in rows[
        "| Fitness grid, `python -m bench.bench_fitness`"]
    assert ("40.1 images/s *(another sitting and machine: 2025-02-01, Other CPU 1 (8 cores) and Some GPU, "
            "torch 2.12.0+cpu)*") in rows["| train loop, `python -m bench.bench_gpu`"]
    assert "*(another sitting and machine: 2025-03-04, Other CPU 1" in rows["| decode, `python -m bench.bench_decode`"]
    assert "another" not in rows["| ingest, `python -m bench.bench_ingest`"]
    assert "**5.75 images/s** of 4 reading(s)" in block


def test_the_sitting_is_that_of_the_latest_calibration(tmp_path):
    records = sitting_records()
    records["later.json"] = fake("bench_ingest", [Row("ingest again", "60 MiB/s")], sitting="S2",
                                 started="2025-03-05T10:00:00Z", finished="2025-03-05T10:01:00Z")
    block = report.render(report.load_all(save(tmp_path, records)))
    assert "60 MiB/s *(another sitting: 2025-03-05, the same machine)*" in block
    records["bench_reference.json"]["sitting"] = records["calibration.json"]["sitting"] = "S2"
    assert report.sitting_of(report.load_all(save(tmp_path, records))) == "S2"


def test_no_records_and_no_calibration_say_so(tmp_path):
    assert "No bench records" in report.render([])
    block = report.render(report.load_all(save(tmp_path, {"i.json": sitting_records()["z_ingest.json"]})))
    assert "**Reference calibration**: none in this sitting" in block


@pytest.mark.parametrize("content, problem", [
    ("{not json", "not a readable bench record"),
    ("[]", "a JSON object is expected"),
    (json.dumps({"bench": "b"}), "no command, sitting, started, finished, machine, rows"),
    (json.dumps({**fake("b", []), "machine": {"cpu": "x"}}), "machine must name cpu, cores, torch"),
    (json.dumps({**fake("b", []), "rows": [{"what": "w"}]}), "every row must have what, ours"),
    (json.dumps(fake("b", [], calibration=[0.0])), "calibration must be a list of positive"),
])
def test_a_bad_record_is_a_one_line_error_naming_the_file(tmp_path, capsys, content, problem):
    bad = tmp_path / "records" / "bad.json"
    bad.parent.mkdir()
    bad.write_text(content, encoding="utf-8")
    with pytest.raises(report.RecordError, match=problem) as err:
        report.load(bad)
    assert str(err.value).startswith(f"{bad}: ")
    page = tmp_path / "page.md"
    page.write_text(f"x\n{report.BEGIN}\n{report.END}\n", encoding="utf-8")
    assert report.main(["--records", str(bad.parent), "--page", str(page)]) == 2
    err_out = capsys.readouterr().err
    assert err_out.count("\n") == 1 and str(bad) in err_out and problem in err_out


def test_the_page_is_rewritten_between_its_markers_and_checked(tmp_path, capsys):
    folder = tmp_path / "records"
    save(folder, sitting_records())
    page = tmp_path / "page.md"
    page.write_text(f"# Title\n\nprose\n\n{report.BEGIN}\nold table\n{report.END}\n\nmore prose\n", encoding="utf-8")
    args = ["--records", str(folder), "--page", str(page)]
    assert report.main([*args, "--check"]) == 1
    assert report.main(args) == 0
    text = page.read_text(encoding="utf-8")
    assert text.startswith("# Title\n\nprose\n\n") and text.endswith(f"{report.END}\n\nmore prose\n")
    assert "old table" not in text and "**5.75 images/s**" in text
    assert report.main([*args, "--check"]) == 0
    (folder / "z_ingest.json").write_text(json.dumps(fake("bench_ingest", [Row("ingest", "61 MiB/s")])))
    assert report.main([*args, "--check"]) == 1
    page.write_text("no markers\n", encoding="utf-8")
    capsys.readouterr()
    assert report.main(args) == 2 and "expected one" in capsys.readouterr().err


def test_docs_benchmarks_is_the_reports_output_for_the_committed_records():
    try:
        listed = subprocess.run(["git", "ls-files", "results/bench/*.json"], cwd=record.ROOT, capture_output=True,
                                text=True, check=True).stdout.split()
    except (FileNotFoundError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the committed records are unknown")
    page = report.PAGE.read_text(encoding="utf-8")
    expected = report.splice(page, report.render(report.load_all([record.ROOT / p for p in listed])))
    assert page == expected, "docs/BENCHMARKS.md is not the report of the committed records: run `python -m bench.report`"


def test_a_record_names_its_command_without_record_and_the_sitting_of_make_bench(tmp_path, monkeypatch):
    monkeypatch.setenv(record.SITTING_ENV, "2025-03-04T10:00:00Z")
    rec = record.write(tmp_path / "out" / "r.json", "bench_x", [Row("what", "1 s", met=True)],
                       ["--size", "2", "--record", "somewhere.json", "--record=else.json", "--name", "a b"],
                       figures={"n": 1}, calibration=[6.5])
    assert rec["command"] == "python -m bench.bench_x --size 2 --name 'a b'"
    assert rec["sitting"] == "2025-03-04T10:00:00Z" and rec["calibration"] == [6.5]
    assert json.loads((tmp_path / "out" / "r.json").read_text()) == rec
    assert report.load(tmp_path / "out" / "r.json")["rows"][0]["met"] is True
    assert set(rec["machine"]) >= {"cpu", "cores", "torch", "torch_threads"}
    monkeypatch.delenv(record.SITTING_ENV)
    assert record.write(tmp_path / "s.json", "bench_x", [], [])["sitting"] == record.STARTED   # a sitting of its own
    assert record.write(None, "bench_x", [], []) is None
