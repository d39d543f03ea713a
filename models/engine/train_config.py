"""``TrainConfig``: params.yaml ``train`` read strictly (pipeline.core.params); code defaults equal params.yaml's. Which of
its settings a checkpoint must match to be resumed: models.engine.identity."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from models.data import RESIZE_MODES, AugmentConfig
from models.device import PRECISIONS
from models.engine.schedule import TRAINABLE
from pipeline.core.params import ParamsError, config_from_section

@dataclass(frozen=True)
class TrainConfig:
    input_size: int = 320
    crop: int | None = 160        # train on crop x crop windows of the input_size letterbox (around an object); None: whole
    crop_small_power: float = 0.0  # the window's object is drawn with probability ~ (box side)^-p; 0: uniformly
    epochs: int = 6
    batch: int = 8                # the GLOBAL batch: split over the ranks under torchrun
    lr_per_image: float = 0.00015625
    warmup_epochs: float = 1.0
    no_aug_epochs: int = 1        # final epochs: no augmentation, L1 loss on
    min_lr_ratio: float = 0.05
    weight_decay: float = 5e-4
    momentum: float = 0.9
    ema_decay: float = 0.99
    ema_ramp: float = 100.0       # decay after n steps: ema_decay * (1 - exp(-n / ema_ramp)); YOLOX: 0.9998, 2000
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    seed: int = 0
    workers: int = 0              # data-loader worker processes per rank (0: prepare batches in the training process)
    trainable: str = "all"        # all | depth_head (the detector frozen: BN statistics and weights kept)
    resize: str = "letterbox"     # letterbox | stretch
    device: str = "auto"          # auto | cpu | cuda | cuda:N
    precision: str = "fp32"       # fp32 | fp16 (CUDA) | bf16
    channels_last: bool = True
    sync_bn: bool = False         # SyncBatchNorm across ranks (CUDA only)
    launcher: str = "python"      # dvc.yaml runs `<launcher> -m stages.train` (e.g. torchrun ...)
    dist_timeout_s: float = 600.0  # a collective waiting longer than this fails the run
    val_split: str | None = "val"  # scored after epochs (models.engine.validation) for the curves; None: never
    val_every: int = 3            # validate after every N-th epoch (and always after the last)

    @property
    def train_side(self) -> int:
        """The side of the training batches' images: the crop, or the whole input."""
        return self.input_size if self.crop is None else self.crop

    @classmethod
    def from_params(cls, p: Mapping[str, Any] | None, *, file: str = "params.yaml") -> "TrainConfig":
        cfg = config_from_section(cls, p, "train", file=file,
                                  nested={"augment": lambda v: AugmentConfig.from_params(v, file=file)})
        checks = (
            (cfg.input_size > 0 and cfg.input_size % 32 == 0, "input_size must be a positive multiple of 32"),
            (cfg.crop is None or (0 < cfg.crop <= cfg.input_size and cfg.crop % 32 == 0),
             "crop must be null or a positive multiple of 32 up to input_size"),
            (cfg.crop_small_power >= 0, "crop_small_power must be >= 0"),
            (cfg.epochs >= 1, "epochs must be >= 1"),
            (cfg.batch >= 1, "batch must be >= 1"),
            (cfg.workers >= 0, "workers must be >= 0"),
            (0 <= cfg.no_aug_epochs <= cfg.epochs, "no_aug_epochs must be in [0, epochs]"),
            (cfg.warmup_epochs >= 0, "warmup_epochs must be >= 0"),
            (cfg.dist_timeout_s > 0, "dist_timeout_s must be > 0"),
            (cfg.val_every >= 1, "val_every must be >= 1"),
            (0 <= cfg.ema_decay < 1, "ema_decay must be in [0, 1)"),
            (cfg.ema_ramp > 0, "ema_ramp must be > 0"),
            (cfg.trainable in TRAINABLE, f"trainable must be one of {TRAINABLE}"),
            (cfg.resize in RESIZE_MODES, f"resize must be one of {RESIZE_MODES}"),
            (cfg.precision in PRECISIONS, f"precision must be one of {PRECISIONS}"),
        )
        for ok, message in checks:
            if not ok:
                raise ParamsError(f"{file}: train: {message} ({_values(cfg)})")
        return cfg


def _values(cfg: TrainConfig) -> str:
    d = asdict(cfg)
    return ", ".join(f"{k}={d[k]!r}" for k in ("input_size", "crop", "epochs", "batch", "workers", "no_aug_epochs",
                                                 "trainable", "resize", "precision"))
