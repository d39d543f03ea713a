"""The one dispatch over the download sources (``synthetic | s3 | local``), for the stage and the CLI alike.

Each source's module is imported only when chosen: ``local`` and ``synthetic`` never import an S3 client library.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

SOURCES = ("synthetic", "s3", "local")


class SourceLinkError(RuntimeError):
    """The link failed, not the input (a re-run resumes): the caller exits 1."""


def fetch(source: str, out: str | Path, opts: Mapping[str, Any], *, progress: bool = True) -> dict[str, int] | None:
    """Brings the tree of ``source`` (with its params ``opts``) to ``out``; returns the source's counts (None for
    ``synthetic``). Bad input raises ValueError / FileExistsError / AOTFormatError; a failed link SourceLinkError."""
    out = Path(out)
    if source == "synthetic":
        from pipeline.sources.synthetic import generate

        generate(out, progress=progress, **opts)
        return None
    if source == "s3":
        from pipeline.sources.download import DownloadError, download

        try:
            return download(out, bucket=opts["bucket"], parts=opts["parts"], partial=opts["partial"],
                            flights=opts["flights"], workers=opts["workers"], attempts=opts["attempts"],
                            endpoint_url=opts.get("endpoint_url"), profile=opts.get("profile"),
                            progress=progress).counts
        except DownloadError as exc:
            raise SourceLinkError(str(exc)) from None
    if source == "local":
        from pipeline.sources.local import use_local

        return use_local(opts.get("root") or out, out, parts=opts["parts"], partial=opts["partial"],
                         flights=opts["flights"], workers=opts["workers"], hash_files=opts.get("hash", True),
                         progress=progress).counts
    raise ValueError(f"download.source: source {source!r} is not available (implemented: {', '.join(SOURCES)})")
