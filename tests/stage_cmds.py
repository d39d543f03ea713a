"""A stage's arguments as dvc.yaml's ``cmd`` passes them, so that a test runs a stage main the way ``dvc repro`` does
(the stage scripts hold no paths of their own)."""

from __future__ import annotations

import shlex
from pathlib import Path

import yaml

from tests.test_dvc_deps import expand_stages

ROOT = Path(__file__).resolve().parents[1]


def dvc_argv(stage: str, *extra: str) -> list[str]:
    """``stage``'s (``name`` or ``name@key``) cmd in the project's dvc.yaml, less ``python -m stages.<name>``."""
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))
    params = yaml.safe_load((ROOT / "params.yaml").read_text(encoding="utf-8"))
    cmd = next(s.cmd for s in expand_stages(dvc, params) if s.name == stage)
    words = shlex.split(cmd)
    return words[words.index("-m") + 2:] + list(extra)
