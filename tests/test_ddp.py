"""DistributedDataParallel on the CPU (gloo), 2 processes: rank shares, identical weights, resume, the 1-process
equivalence, and a failing rank failing the run. Processes are started by torch.multiprocessing, each with the
environment torchrun would give it, so the code under test is the one ``torchrun -m stages.detector`` (or ``stages.train``) runs."""

from __future__ import annotations

import os
import socket
import tempfile
import time
from pathlib import Path
from unittest import mock

import pytest
import torch
import torch.multiprocessing as mp
from torch import nn

from models.data import AugmentConfig, list_source
from models.engine.train_config import TrainConfig
from models.engine.distributed import World, padded_epoch_length
from models.engine.loader import EpochPlan, epoch_loader
from tests.model_fixtures import FakeSample, blob_samples, one_torch_thread  # noqa: F401

# fork: the children start in a blink with torch already imported (spawn costs seconds of imports per rank)
START_METHOD = "fork"
AUG = AugmentConfig(hflip=0.5, translate=0.1, brightness=0.1, contrast=0.1)


def _cfg(**kw) -> TrainConfig:
    base = dict(input_size=64, crop=None, epochs=2, batch=4, lr_per_image=0.01 / 4, warmup_epochs=0.5, no_aug_epochs=1,
                augment=AUG, seed=3, workers=0, device="cpu", dist_timeout_s=60.0)
    return TrainConfig(**{**base, **kw})


@pytest.mark.parametrize("n,batch,world,workers", [(8, 4, 2, 0), (9, 4, 2, 2), (7, 3, 2, 1), (5, 4, 3, 0)])
def test_rank_shares_are_disjoint_and_their_union_is_the_epoch(n, batch, world, workers):
    samples = blob_samples(n, seed=1)
    source = list_source(samples, 5)
    plan = EpochPlan(epoch=2, batch=batch, size=64, aug=AUG, seed=3)
    order = [s.key for s in source.samples_for_epoch(2)]
    per_rank = []
    for rank in range(world):
        batches = list(epoch_loader(source, plan, World(rank, world, rank, world), workers=workers))
        assert len(batches) == -(-padded_epoch_length(n, batch, world) // batch)  # same step count on every rank
        per_rank.append([k for b in batches for k in b.keys])
    pad = padded_epoch_length(n, batch, world) - n
    everything = sorted(k for keys in per_rank for k in keys)
    assert everything == sorted(order + order[:pad])        # nothing dropped; only the documented pad doubled
    if pad == 0:
        assert not set(per_rank[0]) & set(per_rank[1])
    # one process sees exactly the epoch, in order, and its images do not depend on the workers
    single = list(epoch_loader(source, plan, World(), workers=workers))
    assert [k for b in single for k in b.keys] == order
    again = list(epoch_loader(source, plan, World(), workers=0))
    assert all(torch.equal(a.images, b.images) for a, b in zip(single, again))


@pytest.mark.parametrize("n,batch,world,workers", [(9, 4, 2, 2), (12, 3, 1, 3), (7, 3, 2, 1)])
def test_each_worker_and_rank_reads_only_the_samples_it_prepares(monkeypatch, n, batch, world, workers):
    """No sample is read twice across the workers and ranks of an epoch (apart from the documented pad): each reads
    its own batches at its own positions; together they read the epoch."""
    import types

    import models.engine.loader as loader
    from models.data import SampleSource

    samples = blob_samples(n, seed=4)
    base = list_source(samples, 2)
    plan = EpochPlan(epoch=1, batch=batch, size=64, aug=AUG, seed=3)
    reads: dict[tuple[int, int], list[int]] = {}
    for rank in range(world):
        for worker in range(workers):
            mine = reads.setdefault((rank, worker), [])

            def load(i, mine=mine):
                mine.append(i)
                return base.load(i)
            monkeypatch.setattr(loader, "get_worker_info", lambda w=worker: types.SimpleNamespace(num_workers=workers,
                                                                                                 id=w))
            batches = list(loader.EpochBatches(SampleSource(base.order, load, n), plan, World(rank, world, rank, world)))
            assert [k for b in batches for k in b.keys] == [samples[i].key for i in mine]
    every = [i for r in reads.values() for i in r]
    pad = padded_epoch_length(n, batch, world) - n
    order = base.order(1)
    assert sorted(every) == sorted(order + order[:pad])   # the pad repeats the epoch's first samples
    assert len(set(every)) == n


class FrozenBN(nn.BatchNorm2d):
    """BatchNorm that always normalises with its running statistics: the batch split cannot change it."""

    def train(self, mode: bool = True):
        return super().train(False)


def _freeze_bn(model: nn.Module) -> nn.Module:
    for m in model.modules():
        if type(m) is nn.BatchNorm2d:
            m.__class__ = FrozenBN
    return model


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank_main(rank: int, world_size: int, port: int, out: str, job: dict) -> None:
    """One rank, as torchrun would start it: its environment, the process group, ``fit``."""
    os.environ.update({"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port), "RANK": str(rank),
                       "WORLD_SIZE": str(world_size), "LOCAL_RANK": str(rank),
                       "LOCAL_WORLD_SIZE": str(world_size)})
    torch.set_num_threads(1)
    from models.engine.distributed import destroy_process_group, init_process_group, world_from_env
    from models.engine.loop import FitOptions, ShardSteps, fit
    from models.network.yolox import build_yolox

    world = world_from_env()
    cfg = job["cfg"]
    init_process_group(world, torch.device("cpu"), cfg.dist_timeout_s)
    try:
        torch.manual_seed(0)
        model = _freeze_bn(build_yolox())
        samples = job.get("samples") or blob_samples(job.get("n", 8), seed=2)
        fit(model, ShardSteps(list_source(samples, job.get("shuffle", 3))), cfg, job["ckpt_dir"],
            FitOptions(progress=False, world=world, stop_after_epochs=job.get("stop")))
        torch.save(model.state_dict(), Path(out) / f"rank{rank}.pt")
    finally:
        destroy_process_group()


def _launch(tmp: Path, name: str, job: dict, world_size: int = 2) -> list[dict]:
    out = tmp / name
    out.mkdir()
    # start_processes leaves a rank's error file (pytorch-errorfile-*.pickle) in the temp folder when the rank
    # fails, as some of these tests make it do: keep them in the test's folder, not /tmp
    with mock.patch.object(tempfile, "tempdir", str(out)):
        mp.start_processes(_rank_main, args=(world_size, _free_port(), str(out), job), nprocs=world_size,
                           start_method=START_METHOD, join=True)
    return [torch.load(out / f"rank{r}.pt") for r in range(world_size)]


def _single(tmp: Path, cfg: TrainConfig) -> dict:
    from models.engine.loop import FitOptions, ShardSteps, fit
    from models.network.yolox import build_yolox

    torch.manual_seed(0)
    model = _freeze_bn(build_yolox())
    fit(model, ShardSteps(list_source(blob_samples(8, seed=2), 3)), cfg, tmp / "single", FitOptions(progress=False))
    return model.state_dict()


def test_two_ranks_hold_identical_weights_after_a_step(tmp_path):
    cfg = _cfg(input_size=32, epochs=1, no_aug_epochs=0, warmup_epochs=0.0)   # one step at the full lr
    a = _launch(tmp_path, "one_step", {"cfg": cfg, "ckpt_dir": str(tmp_path / "ck"), "n": 4})
    init = _init_state()
    assert any(not torch.equal(a[0][k], init[k]) for k in init)     # it trained
    for k in a[0]:
        assert torch.equal(a[0][k], a[1][k]), k


@pytest.mark.slow  # four short trainings, two of them 2-process: about a minute on 2 shared cores
def test_two_ranks_train_identical_weights_resume_exactly_and_match_one_process(tmp_path):
    cfg = _cfg()
    a = _launch(tmp_path, "straight", {"cfg": cfg, "ckpt_dir": str(tmp_path / "ck_straight")})
    assert a[0].keys() == a[1].keys()
    for k in a[0]:
        assert torch.equal(a[0][k], a[1][k]), k             # DDP: every rank holds the same weights

    # interrupted after epoch 1 and resumed from rank 0's checkpoint: bit-identical to the straight run
    ck = str(tmp_path / "ck_resumed")
    _launch(tmp_path, "part1", {"cfg": cfg, "ckpt_dir": ck, "stop": 1})
    b = _launch(tmp_path, "part2", {"cfg": cfg, "ckpt_dir": ck})
    for k in a[0]:
        assert torch.equal(a[0][k], b[0][k]), k

    # global batch 4 over 2 ranks vs batch 4 in one process (BN frozen): the same samples per step, gradients
    # averaged over ranks; only the loss normalisation (YOLOX divides by each rank's own foreground count) differs
    one = _single(tmp_path, cfg)
    init = {k: v for k, v in _init_state().items()}
    moved = sum(float((one[k] - init[k]).float().norm()) for k in one if one[k].is_floating_point())
    diff = sum(float((one[k] - a[0][k]).float().norm()) for k in one if one[k].is_floating_point())
    assert moved > 0 and diff / moved < 0.05, (diff, moved)


def _init_state() -> dict:
    from models.network.yolox import build_yolox

    torch.manual_seed(0)
    return _freeze_bn(build_yolox()).state_dict()


def test_a_rank_that_raises_fails_the_run_with_its_message(tmp_path, capfd):
    from pipeline.core.errors import AOTFormatError  # noqa: F401  (the error the bad sample raises)

    samples = blob_samples(8, seed=2)
    # sample 1 (unshuffled) is position 1 of the first global batch: rank 1's, and it is not a PNG
    samples[1] = FakeSample(samples[1].key, b"not a png", {**samples[1].meta, "width": 64, "height": 48})
    job = {"cfg": _cfg(dist_timeout_s=30.0), "ckpt_dir": str(tmp_path / "ck"), "samples": samples,
           "shuffle": None}
    t0 = time.monotonic()
    with pytest.raises(Exception, match="terminated with the following error"):
        _launch(tmp_path, "fails", job)
    assert time.monotonic() - t0 < 60                  # failed, not hung until the 30 s collective timeout x 2
    # whichever rank torch.multiprocessing reports first (rank 0 may only see a closed connection), the failing
    # rank said which it is and why, in one line
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("rank 1/2: error:")]
    assert len(lines) == 1 and "not an 8-bit grayscale PNG" in lines[0] and "000001" in lines[0]
    assert not (tmp_path / "ck" / "last.pt").exists()
