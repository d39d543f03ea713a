"""A run interrupted and resumed writes the checkpoints an uninterrupted run writes, byte for byte: the 2D detector
(the whole network on samples) and a depth head (from a feature cache), stopped at an epoch boundary, in the
middle of an epoch and between a checkpoint's write and its rename; one detector run is SIGKILLed in a subprocess.

A stop is an exception raised where the kill would land: what a kill leaves is the files on disk, and the resumed
fit starts from a new model and another RNG state, as a new process does (the bytes used to differ exactly then:
the pickle memo of the resumed process was another one)."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from models.checkpoint import CHECKPOINT_NAME, checkpoint_bytes, load_checkpoint
from models.data import AugmentConfig, list_source
from models.engine.loop import FitOptions, ShardSteps, fit
from models.engine.train_config import TrainConfig
from models.network.yolox import build_yolox
from pipeline.core.atomic import temporary_path
from tests.model_fixtures import blob_samples, one_torch_thread  # noqa: F401
from tests.test_frozen_features import _features, _train, detector, project  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
QUIET = FitOptions(progress=False)


class Stopped(Exception):
    """Where a kill would land."""


def _cfg() -> TrainConfig:
    return TrainConfig(input_size=64, crop=None, epochs=3, batch=2, lr_per_image=0.01 / 4, warmup_epochs=0.5,
                       no_aug_epochs=1, augment=AugmentConfig(hflip=0.5, translate=0.1, brightness=0.1, contrast=0.1),
                       seed=3, workers=1, channels_last=True)


def stopping(batches, at: tuple[int, int], stop=None):
    """A Steps.batches that stops at batch ``at = (epoch, index)`` (0-based), as a kill mid-epoch would."""
    def stopped(epoch, i):
        raise Stopped(f"epoch {epoch} batch {i}")

    def wrapped(epoch, cfg, world):
        for i, batch in enumerate(batches(epoch, cfg, world)):
            if (epoch, i) == at:
                (stop or stopped)(epoch, i)
            yield batch
    return wrapped


class Interrupted:
    """A fit's steps whose batches stop at ``at``."""

    def __init__(self, steps, at: tuple[int, int], stop=None):
        self.steps, self.name, self.num_samples = steps, steps.name, steps.num_samples
        self.batches = stopping(steps.batches, at, stop)

    def __getattr__(self, name):
        return getattr(self.steps, name)


@pytest.fixture
def saved(monkeypatch):
    """Every checkpoint fit writes, as (epoch, bytes), in order."""
    import models.engine.loop as loop

    written: list[tuple[int, bytes]] = []
    real = loop.save

    def recording(state, ckpt_path, iters_per_epoch):
        real(state, ckpt_path, iters_per_epoch)
        written.append((state.epoch, Path(ckpt_path).read_bytes()))

    monkeypatch.setattr(loop, "save", recording)
    return written


def _detector_fit(out: Path, steps_wrap=None, **options) -> None:
    torch.manual_seed(0)      # as models.train.seeded_model seeds a run (the checkpoint keeps both RNG states)
    random.seed(0)
    model = build_yolox()
    steps = ShardSteps(list_source(blob_samples(4, seed=2), _cfg().seed))
    fit(model, steps_wrap(steps) if steps_wrap else steps, _cfg(), out, FitOptions(progress=False, **options))


def _resume_detector(out: Path) -> None:
    torch.manual_seed(123)        # a new process: other RNG states, a fresh model
    random.seed(123)
    fit(build_yolox(), ShardSteps(list_source(blob_samples(4, seed=2), _cfg().seed)), _cfg(), out, QUIET)


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The uninterrupted detector run: its checkpoint after every epoch."""
    import models.engine.loop as loop

    out = tmp_path_factory.mktemp("straight")
    written, real = [], loop.save
    loop.save = lambda state, path, n: (real(state, path, n), written.append((state.epoch, Path(path).read_bytes())))
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        _detector_fit(out)
    finally:
        loop.save = real
        torch.set_num_threads(threads)
    assert [e for e, _ in written] == [1, 2, 3]
    return dict(written)


@pytest.mark.parametrize("at", [(1, 0), pytest.param((1, 1), marks=pytest.mark.slow), (2, 1)],
                         ids=["epoch-start", "mid-epoch-2", "mid-epoch-3"])
def test_a_detector_stopped_in_an_epoch_resumes_to_the_same_bytes(tmp_path, straight, saved, at):
    with pytest.raises(Stopped):
        _detector_fit(tmp_path, lambda steps: Interrupted(steps, at))
    assert load_checkpoint(tmp_path / CHECKPOINT_NAME)["epoch"] == at[0]
    saved.clear()
    _resume_detector(tmp_path)
    assert [e for e, _ in saved] == list(range(at[0] + 1, 4))
    for epoch, data in saved:   # every checkpoint after the resume, not only the last
        assert data == straight[epoch], f"epoch {epoch}: the resumed checkpoint's bytes differ"


@pytest.mark.slow
def test_a_detector_stopped_before_a_checkpoints_rename_resumes_to_the_same_bytes(tmp_path, straight, monkeypatch):
    import pipeline.core.atomic as atomic

    real, calls = os.replace, []

    def replace_then_die(src, dst):
        calls.append(dst)
        if len(calls) == 2:        # epoch 2's last.pt written in full under its temporary name, never renamed
            raise Stopped("before the rename")
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace_then_die)
    with pytest.raises(Stopped):
        _detector_fit(tmp_path)
    monkeypatch.undo()
    temporary_path(tmp_path / CHECKPOINT_NAME).write_bytes(straight[2][:1000])   # what a kill mid-write leaves
    assert load_checkpoint(tmp_path / CHECKPOINT_NAME)["epoch"] == 1
    _resume_detector(tmp_path)
    assert (tmp_path / CHECKPOINT_NAME).read_bytes() == straight[3]
    assert sorted(p.name for p in tmp_path.iterdir()) == [CHECKPOINT_NAME]   # the torn temporary file is gone


def test_a_checkpoints_bytes_are_a_function_of_its_values():
    """The same values give the same bytes whatever objects, storages and strides hold them."""
    w = torch.arange(24.0).reshape(2, 3, 2, 2)
    a = {"model": {"w": w, "v": w[0]}, "history": [{"epoch": 1}, {"epoch": 2}], "names": ["lr", "lr"]}
    key = "".join(["ep", "och"])           # an equal string that is another object (as unpickling makes it)
    b = {"model": {"w": w.contiguous(memory_format=torch.channels_last), "v": w[0].clone()},
         "history": [{"epoch": 1}, {key: 2}], "names": ["lr", "".join(["l", "r"])]}
    assert checkpoint_bytes(a) == checkpoint_bytes(b)
    assert checkpoint_bytes(a) != checkpoint_bytes({**a, "history": [{"epoch": 1}]})


# -- a depth head from the feature cache (train@<variant>'s frozen fine-tune) -----------------------------------

def _head_fit(out: Path, **kw) -> dict:
    from models.train import train_from_features
    from pipeline.core.variants import get_variant

    return train_from_features(get_variant("cls_ce", "params.yaml", seed=0), "data/features/seed0", out, seed=0,
                               shards="data/shards", progress=False, curated="data/curated", **kw)


@pytest.mark.slow
def test_a_head_stopped_at_or_inside_an_epoch_resumes_to_the_same_bytes(project, saved, monkeypatch):
    from models.engine.frozen import CachedSteps

    assert _features() == 0
    _head_fit(Path("straight"))
    reference = dict(saved)
    assert sorted(reference) == [1, 2]

    saved.clear()
    _head_fit(Path("boundary"), stop_after_epochs=1)          # stopped after epoch 1's checkpoint
    _head_fit(Path("boundary"))
    assert saved[-1] == (2, reference[2])

    real = CachedSteps.batches
    monkeypatch.setattr(CachedSteps, "batches", lambda self, *a: stopping(real.__get__(self), (1, 2))(*a))
    with pytest.raises(Stopped):
        _head_fit(Path("mid"))
    monkeypatch.setattr(CachedSteps, "batches", real)
    saved.clear()
    torch.manual_seed(99)
    random.seed(99)
    _head_fit(Path("mid"))
    assert saved == [(2, reference[2])]
    for run in ("boundary", "mid"):
        assert Path(run, CHECKPOINT_NAME).read_bytes() == Path("straight", CHECKPOINT_NAME).read_bytes(), run


# -- a real SIGKILL ------------------------------------------------------------------------------------------------

def child(out: str, kill_at: str) -> None:
    """A detector fit in its own process that SIGKILLs itself at batch ``kill_at`` ("epoch,index"; "" to finish)."""
    torch.set_num_threads(1)
    if not kill_at:
        _resume_detector(Path(out))
        return
    at = tuple(int(v) for v in kill_at.split(","))
    _detector_fit(Path(out), lambda steps: Interrupted(steps, at, lambda *_: os.kill(os.getpid(), signal.SIGKILL)))


@pytest.mark.slow
def test_a_detector_sigkilled_mid_epoch_resumes_in_a_new_process_to_the_same_bytes(tmp_path, straight):
    def run(kill_at: str) -> subprocess.CompletedProcess:
        code = f"from tests.test_resume_bytes import child; child({str(tmp_path)!r}, {kill_at!r})"
        return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)

    killed = run("1,1")
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert load_checkpoint(tmp_path / CHECKPOINT_NAME)["epoch"] == 1
    resumed = run("")
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming" in resumed.stdout
    assert (tmp_path / CHECKPOINT_NAME).read_bytes() == straight[3]


# -- train@<variant>'s record: never kept before its outputs are complete --------------------------------------------

def _seed_outputs() -> dict[str, bytes]:
    return {p.as_posix(): p.read_bytes() for sub in ("checkpoints", "curves", "predictions")
            for p in sorted(Path(f"results/{sub}/cls_ce").rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_a_head_stopped_at_any_write_leaves_no_record_that_passes_and_resumes_to_the_same_bytes(project, monkeypatch):
    """train@cls_ce stopped at its k-th rename (each output complete under its temporary name, not yet in place),
    for every k: the seed's record (inputs.json, which lets a later run keep it) never passes before the run's last
    write, and the run after it writes the bytes of an uninterrupted one."""
    import pipeline.core.atomic as atomic
    from models.engine.run_record import RECORD

    assert _features() == 0
    renames, real = [], os.replace
    monkeypatch.setattr(atomic.os, "replace", lambda src, dst: (renames.append(Path(dst).name), real(src, dst))[1])
    assert _train("cls_ce") == 0
    reference = _seed_outputs()
    count = len(renames)
    assert count >= 3 and Path(renames[-1]).name == RECORD, renames   # the record goes last

    def stop_at(k: int):
        calls = []

        def replace(src, dst):
            calls.append(dst)
            if len(calls) == k:
                raise Stopped(f"before rename {k}: {dst}")
            real(src, dst)
        return replace

    for k in range(1, count + 1):
        for sub in ("checkpoints", "curves", "predictions"):
            shutil.rmtree(f"results/{sub}/cls_ce", ignore_errors=True)
        monkeypatch.setattr(atomic.os, "replace", stop_at(k))
        with pytest.raises(Stopped):
            _train("cls_ce")
        assert not Path("results/checkpoints/cls_ce/seed0", RECORD).exists(), k
        monkeypatch.setattr(atomic.os, "replace", real)
        assert _train("cls_ce") == 0
        assert _seed_outputs() == reference, f"stopped before rename {k} ({renames[k - 1]})"
