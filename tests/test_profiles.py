"""Profiles merge onto params.yaml and still describe valid runs (a typo in a profile fails here, not after hours)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from models.engine.train_config import TrainConfig
from pipeline.core.variants import load_variants
from pipeline.core.profiles import apply_profile, deep_merge

ROOT = Path(__file__).resolve().parents[1]


def test_deep_merge_merges_mappings_and_replaces_the_rest():
    base = {"a": {"b": 1, "c": [1, 2]}, "d": 1}
    out = deep_merge(base, {"a": {"c": [3]}, "e": 2})
    assert out == {"a": {"b": 1, "c": [3]}, "d": 1, "e": 2}
    assert base == {"a": {"b": 1, "c": [1, 2]}, "d": 1}   # the base is left alone


@pytest.mark.parametrize("profile", ["smoke", "paper"])
def test_profile_gives_valid_training_for_every_variant(profile, tmp_path):
    merged = apply_profile(ROOT / "params.yaml", ROOT / "profiles" / f"{profile}.yaml", tmp_path / "params.yaml")
    assert yaml.safe_load((tmp_path / "params.yaml").read_text()) == merged
    variants = load_variants(merged)
    assert len(variants) == 16
    configs = {name: TrainConfig.from_params(v.train) for name, v in variants.items()}
    if profile == "paper":
        assert merged["download"]["source"] == "s3" and configs["2d_only"].input_size == 2464
        assert all(c.trainable == "all" and c.epochs == 15 for c in configs.values())
        # the same start for every model: no depth variant starts from the 2d_only checkpoint
        assert all(v.init is None for v in variants.values())
        c = configs["ordinal"]
        assert (c.resize, c.batch, c.precision, c.input_size) == ("stretch", 14, "fp16", 2464)
        assert merged["train"]["launcher"] == "torchrun --standalone --nproc_per_node 2"
    else:
        assert configs["ordinal"].trainable == "depth_head"


def test_the_applied_profile_is_recorded(tmp_path):
    """REPORT.md names the profile from the key apply_profile writes (none: the embedded default)."""
    base = tmp_path / "params.yaml"
    base.write_text("profile: null\na: {b: 1}\n")
    (tmp_path / "paper.yaml").write_text("a: {b: 2}\n")
    (tmp_path / "extra.yaml").write_text("c: 3\n")
    assert apply_profile(base, tmp_path / "paper.yaml")["profile"] == "paper"
    assert apply_profile(base, tmp_path / "extra.yaml")["profile"] == "paper + extra"
    assert yaml.safe_load(base.read_text()) == {"profile": "paper + extra", "a": {"b": 2}, "c": 3}
    (tmp_path / "bad.yaml").write_text("profile: x\n")
    with pytest.raises(ValueError, match="must not set 'profile'"):
        apply_profile(base, tmp_path / "bad.yaml")
