"""A kill at any point of any stage: SIGKILL each kind of stage at a random point, run ``dvc repro`` again, and the
final dvc.lock records the outputs of a run that was never interrupted.

On the smoke profile in a scratch copy (tests/smoke.py) with one seed and a two-epoch detector (all the variants
stay: the tables stage lays out the paper's rows). One uninterrupted ``dvc repro`` is the reference. Then, for each
kind of stage in pipeline order, one of its stages is run as for the first time (its lock entry and outputs gone)
and the whole process group -- dvc, the stage, its workers -- is SIGKILLed at a seeded random fraction of the time
that stage took in the reference, as a pre-empted machine or a closed laptop stops them; ``dvc repro`` of it again
must record the reference's outputs (the runtime stage's are measurements: present, not equal), and a last
``dvc repro`` must find nothing to do. DVC's run cache is off (it would restore the outputs instead of running the
stage). The kill lands wherever the fraction falls on this machine, and any landing point must pass; a failure
names the stage, where it was killed and which outputs differ.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from pipeline.core import yaml_roundtrip
from pipeline.core.profiles import apply_profile
from tests.smoke import make_scratch_copy, smoke_env

pytestmark = pytest.mark.slow

SEED = 41                      # the kill points' RNG
# One stage of each kind, in pipeline order.
KILLED = ("code_deps", "download", "ingest", "fix_labels", "subsample", "split", "shard", "histograms", "export",
          "detector@0", "features@0", "train@cls_sa_sl1", "evaluate@cls_sa_sl1", "suspects", "review", "runtime",
          "tables")
MEASURED = {"runtime"}         # outputs that are timings: present, not equal
DEADLINE_S = 600               # one dvc repro, at most


def fault_profile(repo: Path) -> None:
    """The smoke profile with one seed, the detector trained two epochs (so that a kill in the second leaves a
    checkpoint to resume)."""
    params = repo / "params.yaml"
    apply_profile(params, repo / "profiles" / "smoke.yaml")
    doc = yaml_roundtrip.load(params)
    doc["seeds"] = [0]
    doc["variants"]["2d_only"]["train"] = {"epochs": 2}
    yaml_roundtrip.dump(doc, params)


def forget(repo: Path, stage: str) -> None:
    """As if ``stage`` had never run: its dvc.lock entry and every output it wrote are gone (its inputs stay)."""
    path = repo / "dvc.lock"
    lock = yaml.safe_load(path.read_text(encoding="utf-8"))
    for out in lock["stages"].pop(stage, {}).get("outs", []):
        target = repo / out["path"]
        if target.is_dir():
            shutil.rmtree(target)
        else:
            target.unlink(missing_ok=True)
    path.write_text(yaml.safe_dump(lock, sort_keys=False), encoding="utf-8")


@dataclass
class Repro:
    """One ``dvc repro`` run: its exit status, output, and when each stage started and ended (seconds from launch)."""
    returncode: int = 0
    output: str = ""
    started: dict[str, float] = field(default_factory=dict)
    ended: dict[str, float] = field(default_factory=dict)
    killed_at: float | None = None     # seconds into the killed stage, None: it had finished first

    def ran(self) -> list[str]:
        return list(self.started)

    def took(self, stage: str) -> float:
        return self.ended[stage] - self.started[stage]


def repro(repo: Path, *args: str, kill: tuple[str, float] | None = None) -> Repro:
    """``dvc repro --no-run-cache <args>`` in its own process group (the run cache would restore a killed stage's
    outputs instead of running it); ``kill = (stage, delay)``: SIGKILL the group ``delay`` seconds after DVC starts
    that stage, unless the stage has ended by then."""
    env = {**smoke_env(repo), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "dvc", "repro", "--no-run-cache", *args], cwd=repo, env=env,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    t0 = time.monotonic()
    result, lines, current = Repro(), [], [None]
    started = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            now = time.monotonic() - t0
            if line.startswith("Running stage '"):
                current[0] = line.split("'")[1]
                result.started[current[0]] = now
                if kill and current[0] == kill[0]:
                    started.set()
            elif line.startswith("Updating lock file") and current[0] is not None:
                result.ended.setdefault(current[0], now)
        started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if kill and started.wait(DEADLINE_S) and kill[0] in result.started:
        at = t0 + result.started[kill[0]] + kill[1]
        while time.monotonic() < at and proc.poll() is None and kill[0] not in result.ended:
            time.sleep(0.01)
        if proc.poll() is None and kill[0] not in result.ended:
            os.killpg(proc.pid, signal.SIGKILL)
            result.killed_at = time.monotonic() - t0 - result.started[kill[0]]
    try:
        result.returncode = proc.wait(DEADLINE_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        result.returncode = proc.wait()
    reader.join(10)
    _wait_for_group_gone(proc.pid)
    result.output = "".join(lines)
    return result


def kill_in(repo: Path, stage: str, fraction: float, took: float) -> tuple[Repro, float]:
    """``stage`` run as for the first time (:func:`forget`) and SIGKILLed ``fraction`` of ``took`` seconds in; where
    the stage ran faster than that (the reference ran on a busier machine), again at half the delay, until the kill
    lands inside it."""
    delay = fraction * took
    for _ in range(6):
        forget(repo, stage)
        killed = repro(repo, "--single-item", stage, kill=(stage, delay))
        if killed.killed_at is not None:
            return killed, delay
        delay /= 2
    raise AssertionError(f"{stage}: finished within {delay:.2f} s six times: no kill landed inside it")


def _wait_for_group_gone(pgid: int, timeout: float = 30.0) -> None:
    """A killed group's processes are gone before the next run starts (none keeps writing outputs)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        except PermissionError:
            return
        time.sleep(0.05)
    raise AssertionError(f"process group {pgid} still alive {timeout} s after the kill")


def lock_outs(repo: Path) -> dict[str, dict[str, str | None]]:
    """stage -> out path -> its hash in dvc.lock (None for the measured stages': presence only)."""
    lock = yaml.safe_load((repo / "dvc.lock").read_text(encoding="utf-8"))
    out = {}
    for name, stage in lock["stages"].items():
        out[name] = {o["path"]: None if name in MEASURED else o.get("md5") or o.get("hash")
                     for o in stage.get("outs", [])}
    return out


def differences(got: dict, want: dict) -> list[str]:
    diff = [f"{s}: missing from dvc.lock" for s in want if s not in got]
    diff += [f"{s}: not in the reference's lock" for s in got if s not in want]
    for s in sorted(set(got) & set(want)):
        for path in sorted(set(got[s]) | set(want[s])):
            if got[s].get(path, "absent") != want[s].get(path, "absent"):
                diff.append(f"{s}: {path}: {got[s].get(path, 'absent')} != reference {want[s].get(path, 'absent')}")
    return diff


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    repo = make_scratch_copy(tmp_path_factory.mktemp("faults") / "repo")
    fault_profile(repo)
    run = repro(repo)
    assert run.returncode == 0, run.output[-5000:]
    assert set(KILLED) <= set(run.ran()), sorted(set(KILLED) - set(run.ran()))
    return repo, run, lock_outs(repo)


def kill_each_kind(repo: Path, took: dict[str, float], ref_lock: dict) -> tuple[list[str], list[str]]:
    """Every stage of ``KILLED`` killed at its random point and re-run in ``repo`` (a finished run whose stages took
    ``took`` seconds and whose dvc.lock outputs are ``ref_lock``): one line per stage, and the failures."""
    rng = random.Random(SEED)
    rows, failures = [], []
    for stage in KILLED:
        killed, _ = kill_in(repo, stage, rng.uniform(0.05, 0.95), took[stage])
        again = repro(repo, "--single-item", stage)
        diff = differences({stage: lock_outs(repo).get(stage, {})}, {stage: ref_lock[stage]})
        rerun = f"{again.took(stage):.2f} s" if stage in again.ended else "nothing to re-run"
        resumed = " (resumed its checkpoint)" if "resuming " in again.output else ""
        rows.append(f"{stage}: killed {killed.killed_at:.2f} s in (reference {took[stage]:.2f} s); re-run {rerun}"
                    f"{resumed}; lock {'equal' if not diff else 'DIFFERS'}")
        if again.returncode != 0 or diff:
            failures.append(f"{stage} killed {killed.killed_at:.2f} s in: dvc repro exit {again.returncode}; "
                            + "; ".join(diff[:6]) + "\n" + again.output[-3000:])
    return rows, failures


def test_every_kind_of_stage_killed_at_a_random_point_comes_back_to_the_same_lock(reference):
    repo, ref_run, ref_lock = reference
    rows, failures = kill_each_kind(repo, {s: ref_run.took(s) for s in KILLED}, ref_lock)
    final = repro(repo)        # nothing left to do: every stage's outputs are the reference's
    print("\n".join(rows))
    assert not failures, "\n\n".join(failures)
    assert final.returncode == 0 and not final.ran(), f"stale after the kills: {final.ran()}\n{final.output[-3000:]}"
    assert not differences(lock_outs(repo), ref_lock)
