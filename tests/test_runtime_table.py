"""Table 02 and results/RUNTIME.md (stage ``runtime``: pipeline.reporting.runtime_table.write_runtime_report on the
runtime JSONs), and the isolation of what they measure: the ``tables`` stage's REPORT.md and tables are
byte-identical whatever milliseconds the runtime JSONs hold, while RUNTIME.md shows them; a runtime JSON missing for
a declared row, one that no row declares, a broken or a stale one is refused with one line naming the file, before
anything is written."""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import pytest
import yaml

from pipeline.core.params import PROJECT_PARAMS, project_section
from pipeline.core.errors import AOTFormatError
from pipeline.reporting.runtime_table import RUNTIME_REPORT, write_runtime_report
from tests.metrics_helpers import project_runtime_rows, write_runtime_jsons
from tests.seeded_run import project_run, write_seeded
from tests.stage_cmds import ROOT, dvc_argv
from tests.test_dvc_deps import expand_stages

# What the runtime stage records about its machine (docs/CONTRACTS.md), as a 2-core CPU run writes it.
CPU = {"device": "cpu (2 threads, 2 cores)", "precision": "fp32", "input_size": 320, "machine": "x86_64 test-cpu",
       "threads": 2, "torch": "2.13.0+cpu"}


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A scratch folder holding the project's params.yaml, the working directory (dvc.yaml's paths are relative)."""
    shutil.copy(PROJECT_PARAMS, tmp_path / "params.yaml")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _write_runtime(root: Path, scale: float = 1.0, **common) -> None:
    """Every row's JSON, its milliseconds multiplied by ``scale`` (another run, or another machine)."""
    folder = root / "results/runtime"
    for name, record in write_runtime_jsons(folder, project_runtime_rows(), **{**CPU, **common}).items():
        for key in ("inference_ms", "postprocess_ms"):
            record[key] *= scale
            record[f"{key}_spread"] = [v * scale for v in record[f"{key}_spread"]]
        (folder / f"{name}.json").write_text(json.dumps(record, indent=2, sort_keys=True), encoding="utf-8")


def _render(project: Path) -> str:
    """What the runtime stage writes from its JSONs, with dvc.yaml's paths."""
    argv = dvc_argv("runtime")
    return write_runtime_report(yaml.safe_load((project / "params.yaml").read_text(encoding="utf-8")),
                                _option_of(argv, "--out"), _option_of(argv, "--tables-out"),
                                _option_of(argv, "--report-out"))


def _option_of(argv: list[str], name: str) -> str:
    return argv[argv.index(name) + 1]


def test_runtime_report_writes_table_02_and_runtime_md(project):
    _write_runtime(project)
    out = _render(project)
    assert "02_performance -> results/runtime_table; report -> results/RUNTIME.md" in out
    assert "(5 rows; 0 of 1 runtime claims hold)" in out
    assert sorted(p.name for p in (project / "results/runtime_table").iterdir()) == [
        "02_performance.csv", "02_performance.md", "02_performance.tex"]
    md = (project / "results/RUNTIME.md").read_text(encoding="utf-8")
    assert (project / "results/runtime_table/02_performance.md").read_text(encoding="utf-8").strip() in md
    # bold: the depth rows' best (2d_only's 10 ms is the reference, never bold); post-processing ties all bold
    assert "| 2D Only | 5,000,000 | 1.50 | 10.0 ms | 1.0 ms |" in md
    assert "| Sigmoid & Smooth L1 | 5,000,000 | 1.50 | **11.0 ms** | **1.0 ms** |" in md
    assert "LaTeX: `results/runtime_table/02_performance.tex`." in md
    assert ("| cls_sa_sl1_sinfit | 13.000 [12.500, 13.600] | 1.000 [0.950, 1.100] | cls_sa_sl1 | cpu (2 threads, 2 cores)"
            " | fp32 | 320 | x86_64 test-cpu | 2 | 2.13.0+cpu | 9 | `results/runtime/cls_sa_sl1_sinfit.json` |") in md
    assert "| A depth head costs about 4 ms of inference | **undecided** |" in md and "do not transfer" in md
    assert "Sigmoid is the best regression" not in md          # the computed claims are REPORT.md's
    assert "differ between runs and between machines" in md and "[REPORT.md](REPORT.md)" in md
    first = (project / "results/RUNTIME.md").read_bytes()
    _render(project)
    assert (project / "results/RUNTIME.md").read_bytes() == first


def _break(project: Path, how: str) -> None:
    folder = project / "results/runtime"
    if how == "missing":
        (folder / "ordinal.json").unlink()
    elif how == "undeclared":
        (folder / "old_row.json").write_text(json.dumps({"inference_ms": 1.0}), encoding="utf-8")
    elif how == "not json":
        (folder / "ordinal.json").write_text("{", encoding="utf-8")
    elif how == "stale":
        record = json.loads((folder / "ordinal.json").read_text(encoding="utf-8"))
        (folder / "ordinal.json").write_text(json.dumps({**record, "variant": "cls_ce"}), encoding="utf-8")
    elif how == "sinfit":
        params = project / "params.yaml"
        params.write_text(params.read_text(encoding="utf-8").replace("sinfit_runtime: cls_sa_sl1_sinfit",
                                                                     "sinfit_runtime: nope"), encoding="utf-8")


@pytest.mark.parametrize("how,message", [
    ("missing", "results/runtime/ordinal.json: no runtime measurement for table 02's row 'ordinal'"),
    ("undeclared", "results/runtime/old_row.json: not a row of table 02"),
    ("not json", "results/runtime/ordinal.json: not JSON"),
    ("stale", "results/runtime/ordinal.json: variant 'cls_ce', but params.yaml runtime.models.ordinal says 'ordinal'"),
    ("sinfit", "params.yaml: tables.sinfit_runtime 'nope' is not a row of runtime.models with interpolation sinfit"),
])
def test_runtime_report_refuses_files_that_are_not_the_declared_rows(project, how, message):
    _write_runtime(project)
    _break(project, how)
    with pytest.raises(AOTFormatError) as refused:
        _render(project)
    assert message in str(refused.value) and "\n" not in str(refused.value)
    assert not (project / "results/RUNTIME.md").exists() and not (project / "results/runtime_table").exists()


def _outputs(project: Path) -> dict[str, bytes]:
    """The text outputs of both stages (the figures' PNGs are the tables stage's too, but matplotlib's)."""
    files = [project / "results/REPORT.md", project / "results/RUNTIME.md",
             *sorted((project / "results/tables").iterdir()), *sorted((project / "results/runtime_table").iterdir())]
    return {p.relative_to(project).as_posix(): p.read_bytes() for p in files}


def test_the_report_does_not_change_when_the_milliseconds_do(project):
    from stages import tables

    seeds = project_section("seeds")
    write_seeded(project / "results", project_run(list(project_section("variants")),
                                                  project_section("depth_variants"), seeds))
    runs = []
    for scale, machine in ((1.0, "x86_64 test-cpu"), (3.5, "a slower machine")):
        _write_runtime(project, scale, machine=machine)
        _render(project)
        assert tables.main(dvc_argv("tables")) == 0
        runs.append(_outputs(project))
    first, second = runs
    assert set(first) == set(second)
    changed = sorted(name for name in first if first[name] != second[name])
    assert changed == ["results/RUNTIME.md", "results/runtime_table/02_performance.csv",
                       "results/runtime_table/02_performance.md", "results/runtime_table/02_performance.tex"]
    report = first["results/REPORT.md"].decode("utf-8")
    assert f"[results/{RUNTIME_REPORT}]({RUNTIME_REPORT})" in report and " ms" not in report
    assert "a slower machine" in second["results/RUNTIME.md"].decode("utf-8")


def _option(cmd: str, name: str) -> str:
    words = shlex.split(cmd)
    return words[words.index(name) + 1]


def test_dvc_yaml_keeps_the_measurements_out_of_the_tables_stage():
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))
    stages = {s.name: s for s in expand_stages(dvc, yaml.safe_load(PROJECT_PARAMS.read_text(encoding="utf-8")))}
    tables, measured = stages["tables"], stages["runtime"]
    assert "--runtime" not in shlex.split(tables.cmd)
    assert not [d for d in tables.deps if d.rstrip("/") == "results/runtime" or d.startswith("results/runtime/")]
    assert not [p for p in tables.params if p.split(".")[0] == "runtime"]
    assert _option(measured.cmd, "--out") == "results/runtime"
    # REPORT.md links RUNTIME_REPORT beside it: that must be where the runtime stage writes
    report = Path(_option(tables.cmd, "--report-out"))
    assert Path(_option(measured.cmd, "--report-out")) == report.parent / RUNTIME_REPORT
    outs = dvc["stages"]["runtime"]["outs"]
    assert all(spec.get("cache") is False for out in outs for spec in out.values())   # git-visible, like REPORT.md
