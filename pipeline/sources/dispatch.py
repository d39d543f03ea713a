"""The one dispatch over the download sources (``synthetic | s3 | local``), for the stage and the CLI alike.

Each source's module is imported only when chosen: ``local`` and ``synthetic`` never import an S3 client library.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pipeline.core.params import ParamsError, check_keys, coerce

SOURCES = ("synthetic", "s3", "local")
# Each source's params (params.yaml download.<source>) and their types: read strictly, so a typo is an error
# naming the key, never a silent default, and a count like ``flights: 1.5`` is refused, not truncated.
SOURCE_KEYS: dict[str, dict[str, Any]] = {
    "synthetic": {"seed": int, "parts": list, "flights": int, "seconds": float, "images": bool, "width": int,
                  "height": int, "hfov_deg": float, "vfov_deg": float, "workers": int,
                  "defects": dict | None},   # planted label defects: checked by pipeline.sources.synthetic.defects
    "s3": {"bucket": str, "parts": list, "partial": bool, "flights": int | None, "workers": int, "attempts": int,
           "endpoint_url": str | None, "profile": str | None},
    "local": {"root": str | None, "parts": list, "partial": bool, "flights": int | None, "workers": int,
              "hash": bool},
}
REQUIRED = {"synthetic": ("seed", "flights", "seconds"), "s3": ("parts",), "local": ("parts",)}


class SourceLinkError(RuntimeError):
    """The link failed, not the input (a re-run resumes): the caller exits 1."""


def source_options(download: Mapping[str, Any] | None, file: str = "params.yaml") -> tuple[str, str, dict]:
    """``(source, out, options)`` from params.yaml's ``download`` section, every sub-section checked strictly
    (the unused sources' too: a typo there is still a typo)."""
    cfg = check_keys(download, ("source", "out", *SOURCES), "download", file)
    source = cfg.get("source")
    if source not in SOURCES:
        raise ParamsError(f"{file}: download.source: {source!r} is not one of {', '.join(SOURCES)}")
    chosen: dict[str, Any] = {}
    for name in SOURCES:
        if name not in cfg and name != source:
            continue
        opts = check_keys(cfg.get(name), SOURCE_KEYS[name], f"download.{name}", file)
        for key, kind in SOURCE_KEYS[name].items():
            if key in opts:
                if kind is list:
                    if not isinstance(opts[key], list) or not all(isinstance(v, str) for v in opts[key]):
                        raise ParamsError(f"{file}: download.{name}.{key}: expected a list of names, got {opts[key]!r}")
                else:
                    opts[key] = coerce(opts[key], kind, f"download.{name}.{key}", file)
        if name == source:
            missing = [k for k in REQUIRED[name] if opts.get(k) is None]
            if missing:
                raise ParamsError(f"{file}: download.{name}: missing {', '.join(missing)}")
            chosen = opts
    out = coerce(cfg.get("out", "data/raw"), str, "download.out", file)
    return source, out, chosen


def fetch(source: str, out: str | Path, opts: Mapping[str, Any], *, progress: bool = True) -> dict[str, int] | None:
    """Brings the tree of ``source`` (with its params ``opts``) to ``out``; returns the source's counts (None for
    ``synthetic``). Bad input raises ValueError / FileExistsError / AOTFormatError; a failed link SourceLinkError."""
    out = Path(out)
    if source == "synthetic":
        from pipeline.sources.synthetic import generate

        generate(out, progress=progress, **opts)
        return None
    if source == "s3":
        from pipeline.sources.s3.client import DownloadError
        from pipeline.sources.s3.source import download

        try:
            return download(out, progress=progress, **opts).counts   # absent keys: download()'s defaults
        except DownloadError as exc:
            raise SourceLinkError(str(exc)) from None
    if source == "local":
        from pipeline.sources.local import use_local

        rest = {k: v for k, v in opts.items() if k not in ("root", "hash")}
        if "hash" in opts:
            rest["hash_files"] = opts["hash"]
        return use_local(opts.get("root") or out, out, progress=progress, **rest).counts
    raise ValueError(f"download.source: source {source!r} is not available (implemented: {', '.join(SOURCES)})")
