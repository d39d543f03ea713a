"""Reading the shards of a split: decoded samples for training, and the label tables for figures and reports.

:func:`iter_samples` streams the tar shards (never loads a whole shard). With a ``shuffle_seed`` the order is
shuffled at read time, WebDataset style, and reproducibly: the shard order is permuted, then samples pass
through a bounded shuffle buffer, both driven by one RNG seeded by ``(shuffle_seed, epoch)`` -- a new epoch gives
a new order, the same (seed, epoch) always the same order. The buffer holds the PNG bytes; images are decoded
only when yielded.

:func:`index_split` and :func:`epoch_refs` give the same order as references (where each sample's bytes lie in its
tar, read from the tar headers alone) and :func:`read_ref` reads one sample: a training data-loader worker then
reads only the samples it prepares instead of streaming the whole split.
"""

from __future__ import annotations

import json
import tarfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

import cv2
import numpy as np
import polars as pl

from pipeline.core.errors import AOTFormatError
from pipeline.shards.manifest import read_manifest, verified_shard
from pipeline.shards.parquet import SCHEMA

DEFAULT_BUFFER = 256
T = TypeVar("T")


class Sample(NamedTuple):
    key: str
    image: np.ndarray | bytes  # (H, W) uint8; the PNG bytes when decode=False
    meta: dict[str, Any]


class SampleRef(NamedTuple):
    """Where one sample lies in its tar: (offset, size) of its JSON and its PNG member's bytes."""
    key: str
    path: Path
    meta_span: tuple[int, int]
    png_span: tuple[int, int]


def shard_paths(shard_dir: str | Path) -> list[Path]:
    """The tar shards of a split in manifest order, each checked against its manifest entry (once per process)."""
    return [verified_shard(shard_dir, s["tar"]) for s in read_manifest(shard_dir)["shards"]]


def _grouped(path: Path, mode: str, value: Callable[[tarfile.TarFile, tarfile.TarInfo], Any],
             ) -> Iterator[tuple[str, dict[str, Any]]]:
    """``(key, {extension: value(tar, member)})`` per sample; members of a sample are consecutive (the WebDataset
    rule), and every sample has a ``json`` and a ``png`` member."""
    def finish(key: str, parts: dict[str, Any]) -> tuple[str, dict[str, Any]]:
        if "json" not in parts or "png" not in parts:
            raise AOTFormatError(f"sample lacks {'json' if 'json' not in parts else 'png'}", file=str(path),
                                 record=key)
        return key, parts

    key, parts = None, {}
    with tarfile.open(path, mode=mode) as tar:
        for member in tar:
            if not member.isfile():
                continue
            k, _, ext = member.name.partition(".")
            if k != key:
                if key is not None:
                    yield finish(key, parts)
                key, parts = k, {}
            parts[ext] = value(tar, member)
    if key is not None:
        yield finish(key, parts)


def _iter_tar(path: Path) -> Iterator[tuple[str, dict[str, Any], bytes]]:
    """``(key, meta, png bytes)`` per sample, streaming the tar."""
    for key, parts in _grouped(path, "r|", lambda tar, member: tar.extractfile(member).read()):
        yield key, json.loads(parts["json"]), parts["png"]


def decode_png(data: bytes, meta: dict[str, Any], *, file: str = "") -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2 or image.dtype != np.uint8:
        raise AOTFormatError("image is not an 8-bit grayscale PNG", file=file, record=meta.get("key"))
    if image.shape != (meta["height"], meta["width"]):
        raise AOTFormatError(f"image is {image.shape[1]}x{image.shape[0]}, labels say "
                             f"{meta['width']}x{meta['height']}", file=file, record=meta.get("key"))
    return image


def _epoch_shards(paths: list[Path], rng: np.random.Generator | None, worker_index: int,
                  num_workers: int) -> list[Path]:
    if not 0 <= worker_index < num_workers:
        raise ValueError(f"worker_index {worker_index} not in [0, {num_workers})")
    if rng is not None:
        paths = [paths[i] for i in rng.permutation(len(paths))]
    return paths[worker_index::num_workers]


def _buffer_shuffle(items: Iterable[T], rng: np.random.Generator, buffer_size: int) -> Iterator[T]:
    """WebDataset's shuffle: fill a buffer, then each new item swaps out a random one; the rest in random order."""
    buffer: list[T] = []
    for item in items:
        if len(buffer) < buffer_size:
            buffer.append(item)
            continue
        j = int(rng.integers(len(buffer)))
        buffer[j], item = item, buffer[j]
        yield item
    for j in rng.permutation(len(buffer)):
        yield buffer[j]


def _epoch_rng(shuffle_seed: int | None, epoch: int) -> np.random.Generator | None:
    return None if shuffle_seed is None else np.random.default_rng([int(shuffle_seed), int(epoch)])


def iter_samples(
    shard_dir: str | Path,
    *,
    shuffle_seed: int | None = None,
    epoch: int = 0,
    buffer_size: int = DEFAULT_BUFFER,
    decode: bool = True,
    worker_index: int = 0,
    num_workers: int = 1,
) -> Iterator[Sample]:
    """Samples of one split. Without ``shuffle_seed``: manifest order (sorted by key). With several data-loader
    workers, each takes every ``num_workers``-th shard of the (shuffled) shard order."""
    rng = _epoch_rng(shuffle_seed, epoch)
    paths = _epoch_shards(shard_paths(shard_dir), rng, worker_index, num_workers)
    stream = ((key, meta, png, path) for path in paths for key, meta, png in _iter_tar(path))
    for key, meta, png, path in (stream if rng is None else _buffer_shuffle(stream, rng, buffer_size)):
        yield Sample(key, decode_png(png, meta, file=str(path)) if decode else png, meta)


def _tar_refs(path: Path) -> list[SampleRef]:
    """Every sample of one tar as a reference, from its headers (tarfile seeks over the member data)."""
    return [SampleRef(key, path, parts["json"], parts["png"])
            for key, parts in _grouped(path, "r:", lambda tar, member: (member.offset_data, member.size))]


def index_split(shard_dir: str | Path) -> dict[Path, list[SampleRef]]:
    """Each tar shard of a split (manifest order) -> its samples as references, in tar order."""
    return {path: _tar_refs(path) for path in shard_paths(shard_dir)}


def epoch_refs(index: Mapping[Path, list[SampleRef]], epoch: int = 0, *, shuffle_seed: int | None = None,
               buffer_size: int = DEFAULT_BUFFER) -> list[SampleRef]:
    """The samples of one epoch in exactly the order :func:`iter_samples` yields them (the same RNG draws over the
    same stream), as references: nothing but the index is read."""
    rng = _epoch_rng(shuffle_seed, epoch)
    paths = _epoch_shards(list(index), rng, 0, 1)
    stream = (ref for path in paths for ref in index[path])
    return list(stream if rng is None else _buffer_shuffle(stream, rng, buffer_size))


def read_ref(ref: SampleRef, *, decode: bool = False) -> Sample:
    """One sample read from its tar by reference (two seeks), its PNG decoded or not."""
    with open(ref.path, "rb") as f:
        f.seek(ref.meta_span[0])
        raw = f.read(ref.meta_span[1])
        f.seek(ref.png_span[0])
        png = f.read(ref.png_span[1])
    if len(raw) != ref.meta_span[1] or len(png) != ref.png_span[1]:
        raise AOTFormatError("tar is shorter than its index says (changed since it was indexed?)", file=str(ref.path),
                             record=ref.key)
    try:
        meta = json.loads(raw)
    except ValueError as exc:
        raise AOTFormatError(f"sample JSON does not parse: {exc}", file=str(ref.path), record=ref.key) from None
    return Sample(ref.key, decode_png(png, meta, file=str(ref.path)) if decode else png, meta)


def read_split_index(shard_dir: str | Path) -> pl.DataFrame:
    """One row per sample (Parquet shard columns, without image bytes) plus ``shard``: the tar holding it."""
    shard_dir = Path(shard_dir)
    frames = []
    for shard in read_manifest(shard_dir)["shards"]:
        df = pl.read_parquet(verified_shard(shard_dir, shard["parquet"]),
                             columns=["key", "part", "flight_id", "frame", "time_ns", "img_name", "width",
                                      "height", "objects"])
        frames.append(df.with_columns(pl.lit(shard["tar"]["name"]).alias("shard")))
    if not frames:
        return pl.from_arrow(SCHEMA.empty_table()).with_columns(pl.lit("").alias("shard")).clear()
    return pl.concat(frames)


def read_split_objects(shard_dir: str | Path) -> pl.DataFrame:
    """One row per object of the split: the frame key columns plus the object fields."""
    index = read_split_index(shard_dir).select("key", "part", "flight_id", "frame", "objects")
    return index.explode("objects").drop_nulls("objects").unnest("objects")
