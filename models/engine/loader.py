"""The training data loader: a torch DataLoader over one epoch's sample order with ``workers`` processes.

Global batch ``b`` of the epoch is prepared by worker ``b % workers``, and a rank keeps its positions of each
global batch (``distributed.batch_positions``); DataLoader hands the workers' batches back round-robin, i.e. in
batch order. The epoch's order is a list of references (models.data.SampleSource: for shards, where each sample
lies in its tar); a worker reads, decodes, resizes and augments only the samples of its own batches at its rank's
positions, each with the RNG of (seed, epoch, sample index): the batches, and so the weights, are the same for any
number of workers. The last global batch is padded to one sample per rank if it is shorter (the epoch's first
samples again, see ``distributed.padded_epoch_length``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from models.data import AugmentConfig, Batch, SampleSource, collate, prepare
from models.engine.distributed import World, batch_positions

if TYPE_CHECKING:
    from models.engine.train_config import TrainConfig


@dataclass(frozen=True)
class EpochPlan:
    epoch: int
    batch: int                 # global batch
    size: int                  # input side
    aug: AugmentConfig | None
    seed: int
    resize: str = "letterbox"
    crop: int | None = None    # a crop x crop window of the size x size input per sample (models.data.crop_window)
    crop_small_power: float = 0.0  # how much the window's object favours small boxes (models.data.crop_window)

    @property
    def input_side(self) -> int:
        """The side of the batch's images."""
        return self.size if self.crop is None else self.crop


def epoch_plan(cfg: TrainConfig, epoch: int) -> EpochPlan:
    """The batches of ``epoch`` under ``cfg`` (the training loop's and the feature cache's: they must agree); the
    final ``no_aug_epochs`` see no augmentation."""
    final_phase = epoch >= cfg.epochs - cfg.no_aug_epochs
    return EpochPlan(epoch, cfg.batch, cfg.input_size, None if final_phase else cfg.augment, cfg.seed, cfg.resize,
                     cfg.crop, cfg.crop_small_power)


class EpochBatches(IterableDataset):
    """This rank's part of every global batch of one epoch, each batch prepared by one worker."""

    def __init__(self, source: SampleSource, plan: EpochPlan, world: World):
        self.source, self.plan, self.world = source, plan, world

    def _own(self, batch_index: int, workers: int, worker: int) -> bool:
        return batch_index % workers == worker

    def __iter__(self) -> Iterator[Batch]:
        info = get_worker_info()
        workers, worker = (1, 0) if info is None else (info.num_workers, info.id)
        if info is not None:
            cv2.setNumThreads(0)   # one thread per worker process: the workers are the parallelism
        plan, world = self.plan, self.world
        refs = self.source.order(plan.epoch)
        n = len(refs)
        for b, start in enumerate(range(0, n, plan.batch)):
            if not self._own(b, workers, worker):
                continue
            positions = list(range(start, min(start + plan.batch, n)))
            if len(positions) < world.size:   # pad a short last batch with the epoch's first samples
                positions += list(range(min(n, world.size - len(positions))))
            yield self._batch(positions, refs)

    def _batch(self, positions: list[int], refs) -> Batch:
        plan, source = self.plan, self.source
        mine = [positions[j] for j in batch_positions(len(positions), self.world)]
        samples = [source.load(refs[i]) for i in mine]
        items = [prepare(s, i, plan.size, aug=plan.aug, seed=plan.seed, epoch=plan.epoch, resize=plan.resize,
                         file=source.name, crop=plan.crop, crop_small_power=plan.crop_small_power)
                 for i, s in zip(mine, samples)]
        return collate(items, [s.key for s in samples], grey=True)


def _keep(batch: Batch) -> Batch:
    return batch


def epoch_loader(source: SampleSource, plan: EpochPlan, world: World, *, workers: int,
                 pin_memory: bool = False) -> Iterator[Batch]:
    """This rank's batches of one epoch in order; ``workers`` 0 prepares them in this process."""
    dataset = EpochBatches(source, plan, world)
    if workers <= 0:
        return iter(dataset)
    return iter(DataLoader(dataset, batch_size=None, num_workers=workers, pin_memory=pin_memory,
                           collate_fn=_keep, prefetch_factor=2, persistent_workers=False))
