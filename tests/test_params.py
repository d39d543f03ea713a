"""The strict params reader: unknown keys and mistyped numbers are refused with the key and section named."""

from dataclasses import dataclass, field
from typing import Optional

import pytest

from pipeline.core.params import ParamsError, check_keys, coerce, config_from_section, project_section


@dataclass(frozen=True)
class Inner:
    p: float = 0.5


@dataclass(frozen=True)
class Outer:
    epochs: int = 4
    lr: float = 0.1
    name: str = "x"
    flag: bool = False
    limit: Optional[int] = None
    inner: Inner = field(default_factory=Inner)


def build(cfg):
    return config_from_section(Outer, cfg, "demo", nested={"inner": lambda v: config_from_section(Inner, v, "demo.inner")})


def test_values_are_coerced_by_field_type():
    cfg = build({"epochs": 3.0, "lr": 1, "limit": 7, "inner": {"p": 1}})
    assert cfg == Outer(epochs=3, lr=1.0, limit=7, inner=Inner(p=1.0))
    assert isinstance(cfg.lr, float) and isinstance(cfg.epochs, int)


def test_unknown_key_names_key_and_section():
    with pytest.raises(ParamsError, match=r"demo: unknown key\(s\) \['epoch'\]"):
        build({"epoch": 3})
    with pytest.raises(ParamsError, match=r"demo.inner: unknown key\(s\) \['q'\]"):
        build({"inner": {"q": 1}})


@pytest.mark.parametrize("key,value", [("epochs", 1.5), ("epochs", True), ("epochs", "4"), ("lr", "fast"),
                                       ("flag", 1), ("name", 3), ("limit", 2.5)])
def test_wrong_types_are_refused_not_truncated(key, value):
    with pytest.raises(ParamsError, match=f"demo.{key}: expected"):
        build({key: value})


def test_optional_accepts_none_and_missing_nested_gets_default():
    assert build({"limit": None}) == Outer()


def test_check_keys_and_coerce_directly():
    assert check_keys(None, ["a"], "s") == {}
    with pytest.raises(ParamsError, match="params.yaml: s: unknown"):
        check_keys({"b": 1}, ["a"], "s")
    assert coerce(2, float, "s.k") == 2.0


def test_project_section_reads_the_shipped_params():
    assert "epochs" in project_section("train")
