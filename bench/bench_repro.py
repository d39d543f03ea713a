"""Benchmark: the whole default run profiled, stage by stage and between stages: ``dvc repro`` from an empty data/
in a clean clone of a revision, beside a reference calibration before and after it.

    python -m bench.bench_repro                          # HEAD
    python -m bench.bench_repro --rev A --rev B          # two revisions in one sitting, alternately
    python -m bench.bench_repro --from-log results/bench/repro/1-abc1234.log   # account a saved run again

Each revision is cloned (``git clone`` of the repository this runs in, or ``--repo``) into a scratch folder, its
``dvc.lock`` removed and ``data/`` emptied, and ``dvc repro`` runs there with the project's venv first on PATH.
Every line DVC prints is stamped as it arrives (results/bench/repro/<run>.log). DVC runs each stage's ``cmd`` as
``$SHELL --noprofile --norc -c CMD``: SHELL points at a ``bash`` of the scratch folder that stamps the command's
start and end around the real bash (bash's own clock, no fork), naming the stage from DVC's ``DVC_STAGE``; a
``sitecustomize`` it puts first on the command's PYTHONPATH stamps when the stage's interpreter was ready and adds
up the wall time spent inside its import statements (main thread, nested imports once), written at exit. Nothing
in the project is changed for it. Per stage, with t0 its "Running stage" line and t1 the next one (or DVC's exit):

- wall: t1 - t0; command: the command's own time (shell + python); DVC: wall - command, split into before the
  command, after it until DVC's "Updating lock file" line (hashing and caching the outputs, reading the lock),
  writing the lock (to DVC's blank line before the next stage), and the next stage's change check (to t1; after
  the last stage: DVC's exit). The lines are stamped as they are read, so DVC's parts hold to the reader's
  latency (milliseconds: "before the command" can read a hair below 0);
- the command split into process start (to the interpreter ready), imports, work, and exit.

The calibration (bench.calibration: fresh ``python -m bench.bench_reference --steps 8 --loop-steps 4``) is read
``--readings`` times before the first run and after every run; a run's figure is wall time x the median of the
readings before and after it: "reference images". Writes results/bench/bench_repro.json (a bench record) and
results/bench/bench_repro.md (the tables).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.record import ROOT, RECORDS, Row, machine, median, utc_now, write, x

BUDGET_IMAGES = 16_200        # the default run's budget: wall time x the reference's bare-step speed
RUNNING = re.compile(r"^Running stage '(?P<stage>[^']+)':\s*$")
LOCK = re.compile(r"^(Updating|Generating) lock file '")
SKIPPED = re.compile(r"^Stage '(?P<stage>[^']+)' (didn't change, skipping|is cached - skipping run)")
TIMES_ENV, PY_ENV = "BENCH_REPRO_TIMES", "BENCH_REPRO_PY"

# The SHELL that DVC runs each stage's command with: named bash, so DVC gives it bash's --noprofile --norc.
WRAPPER = r"""#!{bash}
# Written by bench.bench_repro: the stage command's start and end around the real bash.
log=${BENCH_REPRO_TIMES-}
if [ -z "$log" ]; then exec {bash} "$@"; fi
unset BENCH_REPRO_TIMES
start=${EPOCHREALTIME/,/.}
BENCH_REPRO_PY="$log.py" PYTHONPATH="{hooks}${PYTHONPATH:+:$PYTHONPATH}" {bash} "$@"
rc=$?
end=${EPOCHREALTIME/,/.}
printf '{"stage": "%s", "start": %s, "end": %s, "rc": %d}\n' "$DVC_STAGE" "$start" "$end" "$rc" >> "$log"
exit $rc
"""

SITECUSTOMIZE = '''"""Written by bench.bench_repro: when this interpreter was ready, its time inside imports."""
import os

_log = os.environ.pop("BENCH_REPRO_PY", None)   # popped: processes the stage starts do not record
if _log:
    # builtin modules only, so that the stage's own imports are not made before it asks for them
    import _thread
    import atexit
    import builtins
    import time

    _ready, _spent, _busy = time.time(), [0.0], [False]
    _import, _main = builtins.__import__, _thread.get_ident()

    def _timed_import(*args, **kwargs):
        if _busy[0] or _thread.get_ident() != _main:
            return _import(*args, **kwargs)
        _busy[0], t = True, time.perf_counter()
        try:
            return _import(*args, **kwargs)
        finally:
            _spent[0] += time.perf_counter() - t
            _busy[0] = False

    builtins.__import__ = _timed_import

    def _write():
        import json

        with open(_log, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"stage": os.environ.get("DVC_STAGE"), "pid": os.getpid(), "ready": _ready,
                                 "imports": _spent[0], "exit": time.time()}) + "\\n")

    atexit.register(_write)
'''


class ReproError(RuntimeError):
    """A run that could not be made or read (the message names the revision or file)."""


# ---------------------------------------------------------------- accounting (pure: the test feeds it a fake log)

@dataclass(frozen=True)
class Line:
    t: float
    text: str


def parse_log(text: str, where: str = "log") -> tuple[float, float, int, list[Line]]:
    """(start, end, dvc's exit code, lines) of a stamped log: ``#start T``, ``T text`` lines, ``#end T RC``."""
    start = end = rc = None
    lines = []
    for n, raw in enumerate(text.splitlines(), 1):
        if raw.startswith("#start "):
            start = float(raw.split()[1])
        elif raw.startswith("#end "):
            _, t, code = raw.split()
            end, rc = float(t), int(code)
        else:
            stamp, _, rest = raw.partition(" ")
            try:
                lines.append(Line(float(stamp), rest))
            except ValueError:
                raise ReproError(f"{where}:{n}: not a stamped line: {raw[:80]!r}") from None
    if start is None or end is None:
        raise ReproError(f"{where}: no #start / #end line (the run was cut off)")
    return start, end, rc, lines


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    out = []
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        try:
            out.append(json.loads(raw))
        except json.JSONDecodeError:
            raise ReproError(f"{path}:{n}: not a JSON line") from None
    return out


def kind(stage: str) -> str:
    """A stage's kind: ``train@cls_ce`` -> ``train``."""
    return stage.split("@", 1)[0]


def _first(lines: Iterable[Line], lo: float, hi: float, test) -> float | None:
    return next((ln.t for ln in lines if lo <= ln.t <= hi and test(ln.text)), None)


def account(start: float, end: float, lines: Sequence[Line], commands: Sequence[dict[str, Any]],
            pythons: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per stage and per kind: wall, command, DVC's own time and its parts, process start, imports, work."""
    running = [(ln.t, m["stage"]) for ln in lines if (m := RUNNING.match(ln.text))]
    cmd_by = {}
    for c in commands:
        cmd_by.setdefault(c["stage"], []).append(c)
    py_by = {p["stage"]: p for p in pythons}
    stages = []
    for i, (t0, name) in enumerate(running):
        t1 = running[i + 1][0] if i + 1 < len(running) else end
        row: dict[str, Any] = {"stage": name, "kind": kind(name), "wall_s": t1 - t0}
        cmds = cmd_by.get(name, [])
        if cmds:
            c0, c1 = min(c["start"] for c in cmds), max(c["end"] for c in cmds)
            command = sum(c["end"] - c["start"] for c in cmds)
            lock = _first(lines, c1, t1, LOCK.match)
            blank = _first(lines, lock, t1, lambda s: not s.strip()) if lock is not None else None
            row.update(command_s=command, dvc_s=row["wall_s"] - command, rc=max(c["rc"] for c in cmds),
                       dvc_before_s=c0 - t0,
                       dvc_outputs_s=(lock if lock is not None else t1) - c1,
                       dvc_lock_write_s=None if lock is None else (blank if blank is not None else t1) - lock,
                       dvc_next_s=None if blank is None else t1 - blank)
            py = py_by.get(name)
            if py is not None and len(cmds) == 1:
                row.update(start_s=py["ready"] - c0, imports_s=py["imports"],
                           work_s=py["exit"] - py["ready"] - py["imports"], exit_s=c1 - py["exit"])
        stages.append(row)
    kinds: dict[str, dict[str, Any]] = {}
    for row in stages:
        k = kinds.setdefault(row["kind"], {"stages": 0})
        k["stages"] += 1
        for key, v in row.items():
            if key.endswith("_s") and v is not None:
                k[key] = k.get(key, 0.0) + v
    wall = end - start
    command = sum(r.get("command_s") or 0.0 for r in stages)
    totals = {"wall_s": wall, "stages": len(stages), "command_s": command, "dvc_s": wall - command,
              "dvc_startup_s": (running[0][0] if running else end) - start,
              "skipped": [m["stage"] for ln in lines if (m := SKIPPED.match(ln.text))],
              "unwrapped": [r["stage"] for r in stages if "command_s" not in r]}
    for key in ("start_s", "imports_s", "work_s", "exit_s", "dvc_before_s", "dvc_outputs_s", "dvc_lock_write_s",
                "dvc_next_s"):
        totals[key] = sum(r.get(key) or 0.0 for r in stages)
    return {"stages": stages, "kinds": kinds, "totals": totals}


def account_files(log: Path) -> dict[str, Any]:
    """The accounting of a saved run: its log and, beside it, the commands' times (``.times.jsonl``) and the
    interpreters' (``.times.jsonl.py``)."""
    try:
        text = log.read_text(encoding="utf-8")
    except OSError as exc:
        raise ReproError(f"{log}: {exc.strerror}") from None
    start, end, rc, lines = parse_log(text, str(log))
    times = log.with_suffix(".times.jsonl")
    acc = account(start, end, lines, read_jsonl(times), read_jsonl(Path(f"{times}.py")))
    acc["rc"] = rc
    return acc


# ---------------------------------------------------------------- one run

def git(*args: str, cwd: Path) -> str:
    proc = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ReproError(f"git {' '.join(args)} in {cwd}: {(proc.stderr.strip().splitlines() or ['failed'])[-1]}")
    return proc.stdout.strip()


def resolve(repo: Path, rev: str) -> tuple[str, str]:
    """(sha, subject) of ``rev`` in ``repo``."""
    try:
        sha = git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}", cwd=repo)
    except ReproError:
        raise ReproError(f"bench_repro: --rev {rev}: not a revision of {repo}") from None
    return sha, git("log", "-1", "--format=%s", sha, cwd=repo)


def clean_clone(repo: Path, sha: str, dest: Path) -> None:
    """A clone of ``sha`` with no dvc.lock and an empty data/ (a new user's first ``dvc repro``)."""
    git("clone", "--quiet", "--no-checkout", str(repo), str(dest), cwd=dest.parent)
    git("checkout", "--quiet", "--detach", sha, cwd=dest)
    (dest / "dvc.lock").unlink(missing_ok=True)
    data = dest / "data"
    shutil.rmtree(data, ignore_errors=True)
    data.mkdir()


def hooks(folder: Path) -> Path:
    """The wrapping shell and the interpreter hook, written into ``folder``; returns the shell."""
    bash = shutil.which("bash") or "/bin/bash"
    (folder / "hooks").mkdir(parents=True, exist_ok=True)
    (folder / "hooks" / "sitecustomize.py").write_text(SITECUSTOMIZE, encoding="utf-8")
    shell = folder / "shell" / "bash"
    shell.parent.mkdir(parents=True, exist_ok=True)
    shell.write_text(WRAPPER.replace("{bash}", bash).replace("{hooks}", str(folder / "hooks")), encoding="utf-8")
    shell.chmod(0o755)
    return shell


def repro(clone: Path, venv: Path, shell: Path, log: Path, targets: Sequence[str] = ()) -> int:
    """``dvc repro [targets]`` in ``clone``, every line it prints stamped into ``log``; its exit code."""
    times = log.with_suffix(".times.jsonl")
    for p in (log, times, Path(f"{times}.py")):
        p.unlink(missing_ok=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("DVC_") and k not in (PY_ENV, "PYTHONPATH")}
    env.update(PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}", SHELL=str(shell), DVC_NO_ANALYTICS="1",
               **{TIMES_ENV: str(times)})
    with open(log, "w", encoding="utf-8") as out:
        start = time.time()
        out.write(f"#start {start:.6f}\n")
        proc = subprocess.Popen([str(venv / "bin" / "dvc"), "repro", *targets], cwd=clone, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        assert proc.stdout is not None
        for raw in proc.stdout:
            t = time.time()
            text = raw.decode("utf-8", "replace").rstrip("\r\n").replace("\r", " ")
            out.write(f"{t:.6f} {text}\n")
            if RUNNING.match(text):
                print(f"  ... {text}", file=sys.stderr, flush=True)
        rc = proc.wait()
        out.write(f"#end {time.time():.6f} {rc}\n")
    return rc


# ---------------------------------------------------------------- the tables

def _s(v: float | None) -> str:
    return "" if v is None else f"{v:,.1f}"


COLUMNS = (("wall_s", "wall s"), ("command_s", "command s"), ("dvc_s", "DVC s"), ("dvc_before_s", "DVC before"),
           ("dvc_outputs_s", "DVC outputs + lock read"), ("dvc_lock_write_s", "DVC lock write"),
           ("dvc_next_s", "next stage's check"), ("start_s", "process start"), ("imports_s", "imports"),
           ("work_s", "work"), ("exit_s", "exit"))


def _subject(r: dict[str, Any]) -> str:
    """The revision as a table cell: its sha and the first words of its subject."""
    subject = r["subject"] if len(r["subject"]) <= 72 else r["subject"][:71].rstrip() + "…"
    return f"{r['sha'][:10]} {subject}".replace("|", "\\|")


def markdown(runs: Sequence[dict[str, Any]], machine: str) -> str:
    out = ["# The default run, profiled", "",
           f"Written by `python -m bench.bench_repro` (its docstring: what each column measures) on {machine}. "
           "Seconds; DVC s = wall - command; the command = process start + imports + work + exit.", ""]
    if len(runs) > 1:
        out += ["| run | revision | wall s | command s | DVC s | reference bare step, median images/s | "
                "reference images |", "|---|---|---|---|---|---|---|"]
        for r in runs:
            t = r["totals"]
            med = "" if r["median"] is None else f"{r['median']:.2f}"
            images = "" if r["reference_images"] is None else f"{r['reference_images']:,.0f}"
            out.append(f"| {r['label']} | {_subject(r)} | {_s(t['wall_s'])} | {_s(t['command_s'])} "
                       f"| {_s(t['dvc_s'])} | {med} | {images} |")
        out.append("")
    for r in runs:
        t = r["totals"]
        cal = r["calibration"]
        out += [f"## {r['label']}: {_subject(r)}", "",
                f"{r['started']} to {r['finished']}: {t['stages']} stages, wall {t['wall_s']:,.1f} s "
                f"(DVC's start before the first stage {t['dvc_startup_s']:,.1f} s); dvc exit code {r['rc']}. "
                f"Calibration before {', '.join(f'{v:.2f}' for v in cal['before']) or 'none'}, after "
                f"{', '.join(f'{v:.2f}' for v in cal['after']) or 'none'} images/s"
                + (f": median {r['median']:.2f}, **{r['reference_images']:,.0f} reference images**."
                   if r["median"] is not None else "."), ""]
        if t["unwrapped"]:
            out += [f"Stages without a command record: {', '.join(t['unwrapped'])}.", ""]
        head = "| | stages | " + " | ".join(h for _, h in COLUMNS) + " |"
        out += ["By kind:", "", head, "|---|---:|" + "---:|" * len(COLUMNS)]
        for name, k in sorted(r["kinds"].items(), key=lambda kv: -kv[1]["wall_s"]):
            out.append(f"| {name} | {k['stages']} | " + " | ".join(_s(k.get(c)) for c, _ in COLUMNS) + " |")
        out.append(f"| all | {t['stages']} | " + " | ".join(_s(t.get(c)) for c, _ in COLUMNS) + " |")
        out += ["", "By stage, in DVC's order:", "", "| stage | " + " | ".join(h for _, h in COLUMNS) + " |",
                "|---|" + "---:|" * len(COLUMNS)]
        for s in r["stages"]:
            out.append(f"| {s['stage']} | " + " | ".join(_s(s.get(c)) for c, _ in COLUMNS) + " |")
        out.append("")
    return "\n".join(out)


def rows(runs: Sequence[dict[str, Any]]) -> list[Row]:
    out = []
    for r in runs:
        t = r["totals"]
        cal = r["calibration"]["before"] + r["calibration"]["after"]
        ours = (f"{t['wall_s']:,.0f} s: stage commands {t['command_s']:,.0f} s (process start + imports "
                f"{t['start_s'] + t['imports_s']:,.0f} s), DVC's own {t['dvc_s']:,.0f} s")
        readings = ", ".join(f"{v:.2f}" for v in cal)
        reference = f"the reference's bare step, median {r['median']:.2f} images/s of {readings}" if cal else \
            "no calibration"
        images = r["reference_images"]
        out.append(Row(f"the whole default run, `dvc repro` from an empty data/ in a clean clone of {r['sha'][:10]} "
                       f"({t['stages']} stages; per stage in results/bench/bench_repro.md)", ours, reference,
                       "" if images is None else f"{images:,.0f} reference images",
                       f"<= {BUDGET_IMAGES:,} reference images", None if images is None else images <= BUDGET_IMAGES))
    shas = list(dict.fromkeys(r["sha"] for r in runs))
    if len(shas) == 2 and all(r["reference_images"] for r in runs):
        cost = {s: median([r["reference_images"] for r in runs if r["sha"] == s]) for s in shas}
        out.append(Row(f"the whole default run, {shas[1][:10]} against {shas[0][:10]} in one sitting",
                       f"{cost[shas[1]]:,.0f} reference images", f"{cost[shas[0]]:,.0f} reference images",
                       f"{x(cost[shas[1]] / cost[shas[0]])} the cost"))
    return out


# ---------------------------------------------------------------- main

def order(revs: Sequence[tuple[str, str]], rounds: int) -> list[tuple[str, str]]:
    """The runs: every revision once a round, reversed every other round (A B, B A, ...), so drift hits both."""
    return [rev for r in range(rounds) for rev in (revs if r % 2 == 0 else list(reversed(revs)))]


def _rel(path: Path) -> str:
    path = path.resolve()
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)


def save(out: Path, runs: list[dict[str, Any]], argv: Sequence[str] | None) -> None:
    """The record (results/bench/bench_repro.json) and the tables (bench_repro.md), rewritten after every run, so
    that a sitting cut off keeps what it measured."""
    readings = (runs[0]["calibration"]["before"] if runs else []) + [v for r in runs for v in r["calibration"]["after"]]
    rec = write(out / "bench_repro.json", "bench_repro", rows(runs), argv, figures={"runs": runs}, calibration=readings)
    m = rec["machine"] if rec else machine()
    (out / "bench_repro.md").write_text(markdown(runs, f"{m['cpu']} ({m['cores']} cores), torch {m['torch']}") + "\n",
                                        encoding="utf-8")


def profile(args: argparse.Namespace, argv: Sequence[str] | None) -> list[dict[str, Any]]:
    from bench.bench_reference import DEFAULT_ENV, missing_env
    from bench.calibration import readings

    repo = (args.repo or Path(git("rev-parse", "--show-toplevel", cwd=ROOT))).resolve()
    revs = [resolve(repo, r) for r in args.rev or ["HEAD"]]
    dvc = args.venv / "bin" / "dvc"
    if not dvc.exists():
        raise ReproError(f"bench_repro: {dvc}: no dvc in the venv (make venv)")
    if args.readings and missing_env(DEFAULT_ENV):
        raise ReproError("bench_repro: the calibration needs the reference: `make bench-env` (or --readings 0)")
    scratch = Path(args.workdir or tempfile.mkdtemp(prefix="bench_repro_")).resolve()
    scratch.mkdir(parents=True, exist_ok=True)
    logs = args.out / "repro"
    logs.mkdir(parents=True, exist_ok=True)
    shell = hooks(scratch)
    python = str(args.venv / "bin" / "python")

    def calibrate(when: str) -> list[float]:
        if args.readings:
            print(f"  ... calibration {when}: {args.readings} reading(s)", file=sys.stderr, flush=True)
        return readings(args.readings, python) if args.readings else []

    runs: list[dict[str, Any]] = []
    before = calibrate("before the first run")
    try:
        for i, (sha, subject) in enumerate(order(revs, args.rounds), 1):
            label = f"{i}-{sha[:7]}"
            clone = scratch / label
            clean_clone(repo, sha, clone)
            print(f"bench_repro: run {label} ({subject}) in {clone}", file=sys.stderr, flush=True)
            started = utc_now()
            log = logs / f"{label}.log"
            rc = repro(clone, args.venv, shell, log, args.target or ())
            finished = utc_now()
            if not args.keep:
                shutil.rmtree(clone, ignore_errors=True)
            after = calibrate(f"after run {label}")
            acc = account_files(log)
            med = median(before + after)
            runs.append({"label": label, "sha": sha, "subject": subject, "started": started, "finished": finished,
                         "log": _rel(log), "calibration": {"before": before, "after": after}, "median": med,
                         "reference_images": None if med is None else acc["totals"]["wall_s"] * med, **acc})
            save(args.out, runs, argv)
            if rc != 0:
                raise ReproError(f"bench_repro: dvc repro of {sha[:10]} failed (exit {rc}): see {_rel(log)}")
            before = after
    finally:
        if not args.keep and not args.workdir:
            shutil.rmtree(scratch, ignore_errors=True)
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.bench_repro", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rev", action="append", help="a revision to profile (default HEAD); twice: before/after")
    parser.add_argument("--rounds", type=int, default=1,
                        help="runs of every revision, the order reversed every other round (default 1)")
    parser.add_argument("--readings", type=int, default=3,
                        help="calibration readings before the first run and after each (default 3; 0: none)")
    parser.add_argument("--target", action="append",
                        help="a stage for `dvc repro` (and what it needs); default the whole run")
    parser.add_argument("--repo", type=Path, help="the repository to clone (default: the one this runs in)")
    parser.add_argument("--venv", type=Path, default=ROOT / ".venv", help="the venv put first on PATH (default .venv)")
    parser.add_argument("--workdir", type=Path, help="scratch folder of the clones (default: a temporary one)")
    parser.add_argument("--keep", action="store_true", help="keep every clone (its data/ and results/)")
    parser.add_argument("--out", type=Path, default=RECORDS, help="where the record, tables and logs go "
                                                                  "(default results/bench)")
    parser.add_argument("--from-log", type=Path, metavar="LOG", help="only account a saved run's log again and "
                                                                      "print its tables (no run)")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.readings < 0:
        parser.error("--rounds must be >= 1 and --readings >= 0")
    from bench.calibration import CalibrationError

    try:
        if args.from_log:
            acc = account_files(args.from_log)
            run = {"label": args.from_log.stem, "sha": "", "subject": str(args.from_log), "started": "?",
                   "finished": "?", "calibration": {"before": [], "after": []}, "median": None,
                   "reference_images": None, **acc}
            print(markdown([run], "the machine of that run"))
            return 0
        runs = profile(args, argv)
    except (ReproError, CalibrationError) as exc:
        print(exc, file=sys.stderr)
        return 2
    for r in runs:
        t = r["totals"]
        images = "" if r["reference_images"] is None else f", {r['reference_images']:,.0f} reference images"
        print(f"{r['label']}: wall {t['wall_s']:,.1f} s, commands {t['command_s']:,.1f} s, DVC {t['dvc_s']:,.1f} s"
              f"{images}")
    print(f"bench_repro: {args.out / 'bench_repro.md'}, {args.out / 'bench_repro.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
