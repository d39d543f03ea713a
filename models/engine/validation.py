"""Validation during training: the EMA weights on a split's shards, scored as ``evaluate@`` scores them.

After every ``train.val_every``-th epoch (and the last), rank 0 predicts the split with the paper's post-processing
(models.predict's defaults: score >= 0.01, class-aware NMS at 0.65, 100 per frame) and scores it with
pipeline.metrics (IoU matching, the paper's t_c x t_IoU grid, no bootstrap): val mAP@[.5:.95], mAP@.5, Fitness and
MALE per epoch, the numbers of the training curves (models.engine.dvclive_log). Reads no params section but ``train``:
the curve is a property of the training run, whatever ``predict``/``evaluate`` say later.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from models.engine.ema import unwrap
from models.predict import PredictConfig, inference_model, predict_samples

VAL_METRICS = ("map", "map50", "fitness", "male")


@dataclass(frozen=True)
class Validator:
    shard_dir: Path
    gt: Any                 # pipeline.metrics.groundtruth.GroundTruth of the predicted frames
    predict: PredictConfig
    codec: Any = None       # the depth codec (None: 2D only, no Fitness/MALE)

    def __call__(self, model: torch.nn.Module) -> dict[str, float | None]:
        from pipeline.metrics.evaluate import evaluate
        from pipeline.predictions import to_table
        from pipeline.shards.reader import iter_samples

        # a fused NHWC copy, as predict@ runs it (bench.bench_inference), the scores of the EMA weights to float rounding
        inference = inference_model(unwrap(model))
        rows = list(predict_samples(inference, iter_samples(self.shard_dir), self.predict, codec=self.codec,
                                    total=len(self.gt.keys), progress=False))
        summary = evaluate(to_table(rows), self.gt, has_depth=self.codec is not None,
                           file=f"{self.shard_dir} (validation)")
        return {k: summary.get(k) for k in VAL_METRICS}


def make_validator(split: str | None, shards: str | Path, curated: str | Path, *, input_size: int, resize: str,
                   codec: Any = None) -> Validator | None:
    """A validator of ``split`` (None when ``split`` is None: no validation). The ground truth is that of the frames
    the split's shards hold (quarantined frames left out), as ``evaluate@`` uses."""
    if split is None:
        return None
    from pipeline.metrics.predicted import predicted_groundtruth

    gt, _ = predicted_groundtruth(Path(curated), Path(shards), split)
    cfg = PredictConfig(input_size=input_size, resize=resize)
    return Validator(Path(shards) / split, gt, cfg, codec)
