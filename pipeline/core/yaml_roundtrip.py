"""Editing a YAML file a person wrote (params.yaml, dvc.yaml) without losing its comments, key order or layout.

ruamel.yaml's round-trip mode keeps comments, anchors, flow and block styles and folded scalars; the settings below
make its output equal the input byte for byte when nothing was changed (``null`` stays ``null``, long lines are not
re-wrapped), so a change shows in ``git diff`` as the lines it touched and nothing else.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML

from pipeline.core.atomic import write_text_atomic


def _yaml() -> YAML:
    yaml = YAML()   # round-trip
    yaml.preserve_quotes = True
    yaml.width = 4096
    yaml.indent(mapping=2, sequence=4, offset=2)
    yaml.representer.add_representer(type(None),
                                     lambda rep, _: rep.represent_scalar("tag:yaml.org,2002:null", "null"))
    return yaml


def load(path: str | Path) -> Any:
    """The document of ``path`` as ruamel's commented mappings and sequences (plain dict/list behaviour)."""
    return _yaml().load(Path(path).read_text(encoding="utf-8"))


def dumps(data: Any) -> str:
    out = io.StringIO()
    _yaml().dump(data, out)
    return out.getvalue()


def dump(data: Any, path: str | Path) -> None:
    """Writes ``data`` to ``path`` (through a temporary file in the same folder, then a rename)."""
    write_text_atomic(path, dumps(data))
