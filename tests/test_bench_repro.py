"""bench.bench_repro: the accounting of a tiny fake stamped log (each stage's wall, command, DVC's parts, process
start, imports), the tables and rows, the order of a before/after sitting, the shell and interpreter hooks run for
real, and (slow) a whole profile of a two-stage DVC repository."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench import bench_repro as br
from bench import report

LOG = """#start 100.000
100.500 Running stage 'download':
100.501 > python -m stages.download
103.000 a line the stage printed
103.400 Generating lock file 'dvc.lock'
103.401 Updating lock file 'dvc.lock'
103.900 
103.950 Stage 'code_deps' didn't change, skipping
104.000 Running stage 'train@a':
104.001 > python -m stages.train --variant a
110.000 Updating lock file 'dvc.lock'
110.600 
110.601 Use `dvc push` to send your updates to remote storage.
#end 111.000 0
"""
COMMANDS = [{"stage": "download", "start": 100.6, "end": 103.2, "rc": 0},
            {"stage": "train@a", "start": 104.1, "end": 109.5, "rc": 0}]
PYTHONS = [{"stage": "download", "pid": 1, "ready": 100.66, "imports": 1.0, "exit": 103.0},
           {"stage": "train@a", "pid": 2, "ready": 104.2, "imports": 2.0, "exit": 109.0}]
DOWNLOAD = {"wall_s": 3.5, "command_s": 2.6, "dvc_s": 0.9, "dvc_before_s": 0.1, "dvc_outputs_s": 0.2,
            "dvc_lock_write_s": 0.5, "dvc_next_s": 0.1, "start_s": 0.06, "imports_s": 1.0, "work_s": 1.34,
            "exit_s": 0.2}
TRAIN = {"wall_s": 7.0, "command_s": 5.4, "dvc_s": 1.6, "dvc_before_s": 0.1, "dvc_outputs_s": 0.5,
         "dvc_lock_write_s": 0.6, "dvc_next_s": 0.4, "start_s": 0.1, "imports_s": 2.0, "work_s": 2.8, "exit_s": 0.5}


def accounted():
    start, end, rc, lines = br.parse_log(LOG)
    assert (start, end, rc) == (100.0, 111.0, 0)
    return br.account(start, end, lines, COMMANDS, PYTHONS)


def test_each_stage_is_split_into_dvcs_time_and_its_commands_parts():
    acc = accounted()
    assert [s["stage"] for s in acc["stages"]] == ["download", "train@a"]
    for got, want in zip(acc["stages"], (DOWNLOAD, TRAIN)):
        assert {k: v for k, v in got.items() if k.endswith("_s")} == pytest.approx(want)
        assert got["rc"] == 0
    t = acc["totals"]
    assert t["wall_s"] == pytest.approx(11.0) and t["command_s"] == pytest.approx(8.0)
    assert t["dvc_s"] == pytest.approx(3.0) and t["dvc_startup_s"] == pytest.approx(0.5)
    assert t["imports_s"] == pytest.approx(3.0) and t["stages"] == 2
    assert t["skipped"] == ["code_deps"] and t["unwrapped"] == []
    assert acc["kinds"]["train"]["stages"] == 1 and acc["kinds"]["train"]["wall_s"] == pytest.approx(7.0)
    # every second of the run is somewhere: DVC's start, then each stage's wall
    assert t["dvc_startup_s"] + sum(s["wall_s"] for s in acc["stages"]) == pytest.approx(t["wall_s"])


def test_a_stage_without_its_command_record_is_named_and_kinds_add_up():
    start, end, _, lines = br.parse_log(LOG)
    acc = br.account(start, end, lines, COMMANDS[:1], PYTHONS[:1])
    assert acc["totals"]["unwrapped"] == ["train@a"] and "command_s" not in acc["stages"][1]
    assert acc["totals"]["command_s"] == pytest.approx(2.6)


def test_a_cut_off_or_garbled_log_is_a_one_line_error_naming_the_file(tmp_path):
    with pytest.raises(br.ReproError, match=r"^run\.log: no #start / #end line"):
        br.parse_log(LOG.replace("#end 111.000 0\n", ""), "run.log")
    with pytest.raises(br.ReproError, match=r"^run\.log:3: not a stamped line"):
        br.parse_log("#start 1\n1.5 ok\ngarbage here\n#end 2 0\n", "run.log")
    log = tmp_path / "1-abc.log"
    log.write_text(LOG, encoding="utf-8")
    (tmp_path / "1-abc.times.jsonl").write_text("{broken\n", encoding="utf-8")
    with pytest.raises(br.ReproError, match=r"1-abc\.times\.jsonl:1: not a JSON line"):
        br.account_files(log)
    with pytest.raises(br.ReproError, match="absent.log"):
        br.account_files(tmp_path / "absent.log")


def test_a_saved_run_is_accounted_again_from_its_files(tmp_path, capsys):
    log = tmp_path / "1-abc.log"
    log.write_text(LOG, encoding="utf-8")
    times = tmp_path / "1-abc.times.jsonl"
    times.write_text("".join(json.dumps(c) + "\n" for c in COMMANDS), encoding="utf-8")
    Path(f"{times}.py").write_text("".join(json.dumps(p) + "\n" for p in PYTHONS), encoding="utf-8")
    acc = br.account_files(log)
    assert acc["rc"] == 0 and acc["stages"] == accounted()["stages"]
    assert br.main(["--from-log", str(log)]) == 0
    out = capsys.readouterr().out
    assert "| download | 3.5 | 2.6 | 0.9 | 0.1 | 0.2 | 0.5 | 0.1 | 0.1 | 1.0 | 1.3 | 0.2 |" in out


def run(label: str, sha: str, before: list[float], after: list[float]) -> dict:
    acc = accounted()
    med = br.median(before + after)
    return {"label": label, "sha": sha, "subject": f"commit {sha}", "started": "2025-03-04T10:00:00Z",
            "finished": "2025-03-04T10:01:00Z", "log": "log", "rc": 0, "calibration": {"before": before, "after": after},
            "median": med, "reference_images": acc["totals"]["wall_s"] * med, **acc}


def test_the_rows_and_tables_give_reference_images_at_the_median_calibration(tmp_path):
    a = run("1-aaaaaaa", "a" * 40, [6.0, 6.2], [5.8, 7.0])     # median 6.1: 11 s x 6.1 = 67.1 images
    b = run("2-bbbbbbb", "b" * 40, [5.8, 7.0], [3.0, 5.0])     # median 5.4: 59.4
    rows = br.rows([a, b])
    assert rows[0].ratio == "67 reference images" and rows[0].met is True
    assert rows[0].target == f"<= {br.BUDGET_IMAGES:,} reference images"
    assert "median 6.10 images/s of 6.00, 6.20, 5.80, 7.00" in rows[0].reference
    assert rows[2].ratio == "0.89x the cost" and rows[2].ours == "59 reference images"
    md = br.markdown([a, b], "Test CPU")
    assert "| 1-aaaaaaa | aaaaaaaaaa commit " + "a" * 40 + " | 11.0 | 8.0 | 3.0 | 6.10 | 67 |" in md  # short: whole
    assert "| train | 1 | 7.0 | 5.4 | 1.6 |" in md and "| all | 2 | 11.0 | 8.0 | 3.0 |" in md
    # the record the report reads: every reading once (before the first run, then after each)
    br.save(tmp_path, [a, b], ["--rev", "A", "--rev", "B"])
    rec = report.load(tmp_path / "bench_repro.json")
    assert rec["calibration"] == [6.0, 6.2, 5.8, 7.0, 3.0, 5.0]
    assert rec["command"] == "python -m bench.bench_repro --rev A --rev B"
    m = rec["machine"]
    assert (tmp_path / "bench_repro.md").read_text(encoding="utf-8") == br.markdown(
        [a, b], f"{m['cpu']} ({m['cores']} cores), torch {m['torch']}") + "\n"


def test_two_revisions_alternate_round_by_round():
    assert br.order(["A", "B"], 3) == ["A", "B", "B", "A", "A", "B"]
    assert br.order(["A"], 2) == ["A", "A"]


def test_the_shell_and_interpreter_hooks_stamp_a_command_as_dvc_runs_it(tmp_path):
    shell = br.hooks(tmp_path)
    times = tmp_path / "t.jsonl"
    env = {**os.environ, "DVC_STAGE": "train@x", br.TIMES_ENV: str(times)}
    code = f"{sys.executable} -c 'import json, os; print(os.environ.get(\"{br.PY_ENV}\"))'"
    proc = subprocess.run([str(shell), "--noprofile", "--norc", "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "None"   # popped: the stage's children do not record
    proc = subprocess.run([str(shell), "--noprofile", "--norc", "-c", "exit 3"], env=env)
    assert proc.returncode == 3
    commands = br.read_jsonl(times)
    assert [(c["stage"], c["rc"]) for c in commands] == [("train@x", 0), ("train@x", 3)]
    assert all(c["end"] >= c["start"] for c in commands)
    (py,) = br.read_jsonl(Path(f"{times}.py"))
    assert py["stage"] == "train@x" and commands[0]["start"] <= py["ready"] <= py["exit"] <= commands[0]["end"]
    assert 0 < py["imports"] < py["exit"] - py["ready"]
    # a shell started without the variable (a stage's own subshell) is plain bash and records nothing
    proc = subprocess.run([str(shell), "-c", "echo plain"], env={k: v for k, v in env.items() if k != br.TIMES_ENV},
                          capture_output=True, text=True)
    assert proc.stdout == "plain\n" and len(br.read_jsonl(times)) == 2


def test_a_bad_revision_is_a_one_line_error(tmp_path, capsys):
    assert br.main(["--rev", "no-such-revision-anywhere", "--readings", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rev no-such-revision-anywhere: not a revision of" in err


DVC_YAML = """stages:
  make:
    cmd: python -c "import json; open('data/a.txt', 'w').write('a')"
    outs:
      - data/a.txt
  use:
    foreach: [x, y]
    do:
      cmd: python -c "open('data/${item}.txt', 'w').write(open('data/a.txt').read() * 2)"
      deps:
        - data/a.txt
      outs:
        - data/${item}.txt
"""


@pytest.mark.slow
def test_a_two_stage_dvc_repository_is_profiled_end_to_end(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    subprocess.run([str(br.ROOT / ".venv" / "bin" / "dvc"), "init", "-q"], cwd=repo, check=True,
                   env={**os.environ, "DVC_NO_ANALYTICS": "1"})
    (repo / "dvc.yaml").write_text(DVC_YAML, encoding="utf-8")
    (repo / "data").mkdir()
    (repo / "data" / "stale.txt").write_text("a new user's clone starts with an empty data/")
    (repo / "dvc.lock").write_text("schema: '2.0'\nstages: {}\n")
    subprocess.run(["git", "add", "-A"], cwd=repo, check=True)
    subprocess.run([*git, "commit", "-qm", "two stages"], cwd=repo, check=True)
    out = tmp_path / "out"
    assert br.main(["--repo", str(repo), "--readings", "0", "--out", str(out), "--workdir",
                    str(tmp_path / "scratch")]) == 0
    rec = report.load(out / "bench_repro.json")
    (run_,) = rec["figures"]["runs"]
    assert [s["stage"] for s in run_["stages"]] == ["make", "use@x", "use@y"] and run_["rc"] == 0
    for s in run_["stages"]:
        assert s["rc"] == 0 and 0 < s["command_s"] < s["wall_s"] and s["imports_s"] > 0 and s["start_s"] > 0
    assert run_["totals"]["unwrapped"] == [] and run_["reference_images"] is None
    assert rec["rows"][0]["ratio"] == "" and rec["rows"][0]["met"] is None
    assert "| use | 2 |" in (out / "bench_repro.md").read_text(encoding="utf-8")
    assert not (tmp_path / "scratch" / run_["label"]).exists()     # the clone goes unless --keep
