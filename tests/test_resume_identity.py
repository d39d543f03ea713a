"""The resume identity (models.engine.identity): what a checkpoint must match to be resumed."""

from __future__ import annotations

from dataclasses import replace

from models.engine.train_config import TrainConfig
from models.engine.identity import NOT_FINGERPRINTED, differences, fingerprint


def _identity(cfg: TrainConfig, **inputs) -> dict:
    return fingerprint(cfg, num_samples=8, w_de=1.0, world_size=1, inputs=inputs)


def test_where_and_how_fast_a_run_goes_is_not_part_of_the_identity():
    cfg = TrainConfig()
    moved = replace(cfg, device="cuda", workers=4, launcher="torchrun", dist_timeout_s=5.0, val_split=None,
                    val_every=3)
    assert set(NOT_FINGERPRINTED) == {"device", "workers", "launcher", "dist_timeout_s", "val_split", "val_every"}
    assert differences(_identity(cfg), _identity(moved)) == []
    # precision changes the numbers: it is part of it
    assert differences(_identity(cfg), _identity(replace(cfg, precision="bf16"))) == ["train"]


def test_changed_inputs_and_a_checkpoint_without_identity_are_differences():
    cfg = TrainConfig()
    old = _identity(cfg, train_manifest_sha256="a" * 64, init_sha256=None)
    new = _identity(cfg, train_manifest_sha256="b" * 64, init_sha256=None)
    assert differences(old, new) == ["train_manifest_sha256"]
    assert differences(None, new) == sorted(k for k, v in new.items() if v is not None)
    assert list(new)[:4] == ["train", "num_samples", "w_de", "world_size"]   # the checkpoint's key order
