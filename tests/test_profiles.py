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


def _comments(text: str) -> list[str]:
    return [line.split("#", 1)[1].strip() for line in text.splitlines() if "#" in line]


def _key_order(data, prefix="") -> list[str]:
    out = []
    for key, value in data.items():
        out.append(prefix + str(key))
        if isinstance(value, dict):
            out += _key_order(value, f"{prefix}{key}.")
    return out


@pytest.mark.parametrize("profile", ["smoke", "paper"])
def test_a_profile_keeps_the_comments_and_the_key_order_of_params_yaml(profile, tmp_path):
    source = (ROOT / "params.yaml").read_text(encoding="utf-8")
    out = tmp_path / "params.yaml"
    merged = apply_profile(ROOT / "params.yaml", ROOT / "profiles" / f"{profile}.yaml", out)
    text = out.read_text(encoding="utf-8")
    # every comment of params.yaml is still there, in its order (the profile's own may be added)
    kept = iter(_comments(text))
    assert all(any(c == k for k in kept) for c in _comments(source)), "a comment of params.yaml was lost"
    # every key keeps its place; a key only the profile has comes after the others of its section
    before, after = _key_order(yaml.safe_load(source)), _key_order(merged)
    assert [k for k in after if k in before] == before
    # the same values as a plain deep merge
    plain = deep_merge(yaml.safe_load(source), yaml.safe_load((ROOT / "profiles" / f"{profile}.yaml").read_text()))
    assert merged == {**plain, "profile": profile}


def test_a_profile_that_changes_nothing_changes_one_line(tmp_path):
    (tmp_path / "empty.yaml").write_text("train: {}\n")
    out = tmp_path / "params.yaml"
    apply_profile(ROOT / "params.yaml", tmp_path / "empty.yaml", out)
    old, new = (ROOT / "params.yaml").read_text().splitlines(), out.read_text().splitlines()
    assert len(old) == len(new) and [(a, b) for a, b in zip(old, new) if a != b] == [
        ("profile: null", "profile: empty")]


def test_an_alias_changed_at_one_place_keeps_its_value_elsewhere(tmp_path):
    (tmp_path / "params.yaml").write_text("profile: null\nbase: &b {x: 1, y: 2}  # shared\nu: *b\nv: *b\n")
    (tmp_path / "p.yaml").write_text("u: {x: 5}\n")
    merged = apply_profile(tmp_path / "params.yaml", tmp_path / "p.yaml")
    assert merged["u"] == {"x": 5, "y": 2} and merged["v"] == merged["base"] == {"x": 1, "y": 2}
    assert "# shared" in (tmp_path / "params.yaml").read_text()
