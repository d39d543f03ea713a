"""Reading params.yaml: stages and CLI commands share one loader so defaults live in one file.

Every config section is read strictly: an unknown key is an error naming the key and the section (a typo never
falls back to a default silently), and numbers are validated, never truncated (``no_aug_epochs: 1.5`` for an
integer field is refused, not read as 1). ``config_from_section`` builds a dataclass that way.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

# The project's own params.yaml (the embedded default): the one source of defaults that code and tests compare to.
PROJECT_PARAMS = Path(__file__).resolve().parents[2] / "params.yaml"

T = TypeVar("T")


class ParamsError(ValueError):
    """A bad params value: the message names the file, the section, the key and the problem."""


# libyaml's loader where PyYAML was built with it (the same documents, ten times faster); params.yaml is read by
# many functions of one stage, so each text is parsed once per process and handed out as a copy.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_PARSED: dict[str, Any] = {}


def load_params(path: str | Path = "params.yaml") -> dict[str, Any]:
    text = Path(path).read_text(encoding="utf-8")
    if text not in _PARSED:
        _PARSED[text] = yaml.load(text, Loader=_LOADER) or {}
    return copy.deepcopy(_PARSED[text])


def section(name: str, path: str | Path = "params.yaml") -> dict[str, Any]:
    """One top-level section; a missing one is a clear error naming the file."""
    params = load_params(path)
    if name not in params:
        raise ParamsError(f"{path}: no section {name!r}")
    return params[name]


def check_keys(cfg: Mapping[str, Any] | None, known: Iterable[str], where: str, file: str = "params.yaml") -> dict:
    """``cfg`` as a dict, refusing keys outside ``known``; ``where`` names the section (e.g. ``train.augment``)."""
    cfg = dict(cfg or {})
    known = set(known)
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise ParamsError(f"{file}: {where}: unknown key(s) {unknown} (known: {sorted(known)})")
    return cfg


def coerce(value: Any, kind: Any, where: str, file: str = "params.yaml") -> Any:
    """``value`` checked against ``kind`` (int, float, bool, str, or Optional of one); ints stay exact.

    An int field refuses 1.5 (and True); a float field takes an int; a bool field takes only true/false.
    """
    origin = typing.get_origin(kind)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        if value is None:
            return None
        if len(args) == 1:
            return coerce(value, args[0], where, file)
        return value
    bad = ParamsError(f"{file}: {where}: expected {getattr(kind, '__name__', kind)}, got {value!r}")
    if kind is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or float(value) != int(value):
            raise bad
        return int(value)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise bad
        return value
    return value


def config_from_section(cls: type[T], cfg: Mapping[str, Any] | None, where: str, *, file: str = "params.yaml",
                        nested: Mapping[str, Callable[[Any], Any]] | None = None,
                        extra: Iterable[str] = ()) -> T:
    """A dataclass ``cls`` from one params section: unknown keys refused, each value coerced to its field's type.

    ``nested`` maps a field to the function that builds it from its sub-mapping (e.g. ``augment``); ``extra`` names
    keys that are allowed in the section but are not fields of ``cls`` (read by someone else).
    """
    nested = dict(nested or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    cfg = check_keys(cfg, set(fields) | set(extra), where, file)
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for name, value in cfg.items():
        if name not in fields:
            continue
        if name in nested:
            kwargs[name] = nested[name](value)
        else:
            kwargs[name] = coerce(value, hints.get(name, Any), f"{where}.{name}", file)
    for name, build in nested.items():
        if name not in kwargs and name in fields:
            kwargs[name] = build(None)
    return cls(**kwargs)


def project_section(name: str) -> dict[str, Any]:
    """A section of the project's own params.yaml (tests use it to prove code defaults equal the file's)."""
    return section(name, PROJECT_PARAMS)
