"""Which frames' images the download stage actually fetched, read from the raw manifest (docs/CONTRACTS.md).

A frame's image is ``pipeline.aot.layout.image_key(part, flight_id, time_ns)``. That key is a one-to-one function
of ``(part, flight_id, time_ns)``, so instead of formatting a key per label, the manifest's image keys are parsed
once (the layout's own pattern, folder equal to the file's flight id, as ``parse_image_key`` demands) into one
sorted array of image times per flight; ingest then tests a whole flight's times with one ``np.isin``.
Keys that are not images (the ImageSets files) are ignored.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.aot.layout import IMAGE_KEY_RE
from pipeline.core.errors import AOTFormatError
from pipeline.sources.manifest import read_manifest

Downloaded = dict[tuple[str, str], np.ndarray]  # (part, flight_id) -> sorted int64 times of its fetched images


def downloaded_images(manifest_path: str | Path) -> Downloaded:
    """The fetched images of every flight listed in the manifest; a manifest without images is an error."""
    import polars as pl  # only here: ingest without a manifest need not load it

    path = Path(manifest_path)
    if not path.is_file():
        raise AOTFormatError("download manifest not found", file=str(path))
    keys = pl.from_arrow(read_manifest(path).select(["key"]))
    images = (
        keys.select(pl.col("key").str.extract_groups(f"^{IMAGE_KEY_RE.pattern}$"))
        .unnest("key")
        .filter(pl.col("part").is_not_null() & (pl.col("dir") == pl.col("flight")))
        .select("part", "flight", pl.col("time").cast(pl.Int64, strict=False))
        .drop_nulls("time")  # a 19-digit time past 2**63 can be no frame's
    )
    if images.height == 0:
        raise AOTFormatError("the manifest lists no images at all (a labels-only tree?); ingest it without the "
                             "manifest (params.yaml ingest.match_manifest: false)", file=str(path))
    images = images.unique().sort("part", "flight", "time")
    counts = images.group_by("part", "flight", maintain_order=True).len()
    times = np.split(images["time"].to_numpy(), np.cumsum(counts["len"].to_numpy())[:-1])
    return {(part, flight): t for (part, flight, _n), t in zip(counts.iter_rows(), times)}


def fetched_frames(frame: np.ndarray, time_ns: np.ndarray, times: np.ndarray) -> np.ndarray:
    """The distinct frame numbers whose image was downloaded: a frame counts when one of its records' times names
    a fetched image (frame/time consistency is checked after, on the fetched frames only)."""
    return np.unique(frame[np.isin(time_ns, times, assume_unique=False)])
