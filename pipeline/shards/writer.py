"""Shards of one split: check images, plan shard boundaries, write tar + Parquet shards and the manifest.

The plan is made before anything is written, from the file sizes, so shard names can carry their total
(``-of-0000N``) and each shard can be written on its own (:func:`write_shard`), in ``workers`` processes: the
bytes of every shard and of the manifest do not depend on the worker count. Each shard is hashed while it is
written (the tar by its writer, the Parquet twin in memory before its one write): nothing is read back. A shard closes at ``samples_per_shard`` samples, or before a sample that would make the tar
larger than ``bytes_per_shard`` (a single sample larger than that still gets a shard of its own).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from pipeline.core.atomic import check_space
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, config_from_section
from pipeline.shards.manifest import MANIFEST_NAME, build_manifest, write_manifest
from pipeline.shards.parquet import parquet_name, write_parquet_shard_hashed
from pipeline.shards.quarantine import check_png
from pipeline.shards.records import SPLITS, SampleRecord, build_split_records, read_curated, read_raw_paths
from pipeline.shards.tarwriter import END_OF_ARCHIVE, TarWriter, member_size


# Options that change how the shards are made, never what they hold: left out of the manifest.
RUN_ONLY_OPTIONS = ("workers",)


@dataclass(frozen=True)
class ShardOptions:
    """The ``shard`` section of params.yaml (defaults = the file's; a test compares them)."""

    samples_per_shard: int = 1000
    bytes_per_shard: int = 500_000_000
    parquet_row_group_size: int = 128
    embed_images: bool = False
    strict: bool = False
    workers: int = 1

    def __post_init__(self):
        if self.samples_per_shard < 1 or self.bytes_per_shard < 1 or self.parquet_row_group_size < 1:
            raise ParamsError("shard: samples_per_shard, bytes_per_shard and parquet_row_group_size must be >= 1")
        if self.workers < 1:
            raise ParamsError(f"shard.workers: must be at least 1 (got {self.workers})")

    @classmethod
    def from_params(cls, params: Mapping[str, Any] | None, file: str = "params.yaml") -> "ShardOptions":
        """The section read strictly: unknown keys refused, numbers checked, never truncated."""
        return config_from_section(cls, params, "shard", file=file)

    def as_dict(self) -> dict[str, Any]:
        """The options recorded in the manifest (those that shape the bytes)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if k not in RUN_ONLY_OPTIONS}


def tar_name(split: str, index: int) -> str:
    return f"{split}-{index:06d}.tar"


def plan_shards(sample_bytes: Sequence[int], samples_per_shard: int, bytes_per_shard: int) -> list[range]:
    """Consecutive index ranges, one per shard, from each sample's size in the tar (its two members)."""
    plan, start, size = [], 0, len(END_OF_ARCHIVE)
    for i, n in enumerate(sample_bytes):
        full = i - start >= samples_per_shard or (i > start and size + n > bytes_per_shard)
        if full:
            plan.append(range(start, i))
            start, size = i, len(END_OF_ARCHIVE)
        size += n
    if start < len(sample_bytes):
        plan.append(range(start, len(sample_bytes)))
    return plan


def quarantine(records: Sequence[SampleRecord], *, progress: bool = False) -> tuple[list, list[dict[str, Any]]]:
    """``([(record, png size), ...] good ones, [quarantine entry, ...])`` in record order."""
    good, bad = [], []
    for rec in tqdm(records, desc="check images", unit="img", disable=not progress):
        result = check_png(rec.image_path, rec.meta["width"], rec.meta["height"])
        if result.ok:
            good.append((rec, result.size))
        else:
            m = rec.meta
            bad.append({"key": rec.key, "part": m["part"], "flight_id": m["flight_id"], "frame": m["frame"],
                        "img_name": m["img_name"], "reason": result.reason, "detail": result.detail})
    return good, bad


class FileReader:
    """Reads whole files into one reused buffer: no fresh allocation (and page faults) per image."""

    def __init__(self) -> None:
        self._buf = bytearray(1 << 20)

    def read(self, path: Path, size: int) -> memoryview:
        """The file's bytes (valid until the next call), which must still be the ``size`` checked before."""
        if len(self._buf) < size + 1:
            self._buf = bytearray(max(size + 1, 2 * len(self._buf)))
        view = memoryview(self._buf)
        got = 0
        fd = os.open(path, os.O_RDONLY)
        try:  # ask for one byte more than expected: it reveals a file that grew
            while got <= size and (n := os.readv(fd, [view[got:size + 1]])):
                got += n
        finally:
            os.close(fd)
        if got != size:
            raise AOTFormatError(f"changed while sharding ({size} -> {got}+ bytes)", file=str(path))
        return view[:size]


def write_shard(split_dir: Path, split: str, index: int, count: int, samples: Sequence[tuple[SampleRecord, int]],
                opts: ShardOptions) -> dict[str, Any]:
    """One tar shard and its Parquet twin; returns the manifest entry."""
    tar_path = split_dir / tar_name(split, index)
    images: list[bytes] | None = [] if opts.embed_images else None
    reader = FileReader()
    with TarWriter(tar_path, size=_tar_bytes([_sample_bytes(s) for s in samples], 1)) as tar:
        for rec, size in samples:
            data = reader.read(rec.image_path, size)
            tar.add_members(((f"{rec.key}.json", rec.json_bytes), (f"{rec.key}.png", data)))
            if images is not None:
                images.append(bytes(data))
        tar_bytes, tar_sha = tar.close()
    pq_path = split_dir / parquet_name(split, index, count)
    pq_bytes, pq_sha = write_parquet_shard_hashed(pq_path, [rec.meta for rec, _ in samples],
                                                  row_group_size=opts.parquet_row_group_size, images=images)
    return {
        "index": index,
        "samples": len(samples),
        "objects": sum(len(rec.meta["objects"]) for rec, _ in samples),
        "first_key": samples[0][0].key,
        "last_key": samples[-1][0].key,
        "tar": {"name": tar_path.name, "bytes": tar_bytes, "sha256": tar_sha},
        "parquet": {"name": pq_path.name, "bytes": pq_bytes, "sha256": pq_sha},
    }


def _write_shard_job(job: tuple) -> dict[str, Any]:
    return write_shard(*job)


def _run_shards(jobs: list[tuple], workers: int, pool=None):
    """Manifest entries in plan order, from a pool of spawned processes (one shard each at a time) or in-process.

    ``pool``: one shared by the splits (:func:`shard_dataset`), so the processes start once per run."""
    if workers <= 1 or len(jobs) <= 1:
        yield from map(_write_shard_job, jobs)
    elif pool is not None:
        yield from pool.imap(_write_shard_job, jobs)
    else:
        with shard_pool(min(workers, len(jobs))) as own:
            yield from own.imap(_write_shard_job, jobs)


def shard_pool(workers: int):
    """Spawned, not forked: the caller may hold threads (polars, pyarrow) that a fork would copy mid-state."""
    return multiprocessing.get_context("spawn").Pool(workers)


def _stale_shards(split_dir: Path, split: str) -> list[Path]:
    return [p for pattern in (f"{split}-*.tar", f"{split}-*-of-*.parquet", MANIFEST_NAME)
            for p in split_dir.glob(pattern)]


def _clear_split_dir(split_dir: Path, split: str) -> None:
    """Removes shards of an earlier run so that no stale shard survives a run that writes fewer."""
    for path in _stale_shards(split_dir, split):
        path.unlink()


def _sample_bytes(good: tuple[SampleRecord, int]) -> int:
    """A sample's bytes in its tar shard: its two members."""
    rec, size = good
    return member_size(len(rec.json_bytes)) + member_size(size)


def _tar_bytes(sample_bytes: Sequence[int], shards: int) -> int:
    return sum(sample_bytes) + shards * len(END_OF_ARCHIVE)


def _split_bytes(good: Sequence[tuple[SampleRecord, int]], opts: ShardOptions) -> int:
    """About what one split's shards take: the tars exactly, their Parquet twins at most the sample JSONs (and the
    images, where they embed them)."""
    sample_bytes = [_sample_bytes(g) for g in good]
    tars = _tar_bytes(sample_bytes, len(plan_shards(sample_bytes, opts.samples_per_shard, opts.bytes_per_shard)))
    return tars + sum(len(rec.json_bytes) + (size if opts.embed_images else 0) for rec, size in good)


def check_shard_space(out_dir: Path, checked: Mapping[str, tuple[list, list]], opts: ShardOptions) -> None:
    """Refuses a run whose shards cannot fit, before any is written: one line naming ``out_dir`` and the space
    needed (the shards of an earlier run, which the run replaces, count as free)."""
    needed = sum(_split_bytes(good, opts) for good, _ in checked.values())
    replaced = sum(p.stat().st_size for s in checked for p in _stale_shards(out_dir / s, s))
    check_space(out_dir, needed, replaced)


def write_split(records: Sequence[SampleRecord], split_dir: str | Path, split: str, opts: ShardOptions,
                *, progress: bool = False, pool=None, checked: tuple[list, list] | None = None) -> dict[str, Any]:
    """Writes every shard of one split and its manifest; returns the manifest. ``checked``: the records'
    :func:`quarantine` already made."""
    split_dir = Path(split_dir)
    good, bad = checked or quarantine(records, progress=progress)
    if bad and opts.strict:
        first = bad[0]
        path = next(r.image_path for r in records if r.key == first["key"])
        raise AOTFormatError(
            f"{len(bad)} frame(s) of split {split!r} quarantined and shard.strict is true; first: "
            f"{first['reason']} ({first['detail']})", file=str(path), record=first["key"],
        )
    split_dir.mkdir(parents=True, exist_ok=True)
    _clear_split_dir(split_dir, split)
    sample_bytes = [_sample_bytes(g) for g in good]
    plan = plan_shards(sample_bytes, opts.samples_per_shard, opts.bytes_per_shard)
    jobs = [(split_dir, split, index, len(plan), [good[i] for i in span], opts) for index, span in enumerate(plan)]
    shards = []
    with tqdm(total=len(good), desc=f"shard {split}", unit="img", disable=not progress) as bar:
        for entry in _run_shards(jobs, opts.workers, pool):
            shards.append(entry)
            bar.update(entry["samples"])
    manifest = build_manifest(split, shards, bad, opts.as_dict())
    write_manifest(split_dir, manifest)
    return manifest


def shard_dataset(curated_dir: str | Path, raw_dir: str | Path, out_dir: str | Path, opts: ShardOptions,
                  *, progress: bool = False) -> dict[str, dict[str, Any]]:
    """Every split of the curated tables -> ``out_dir/<split>/``; returns the manifests by split. A disk too small
    for them all stops the run before anything is written (:func:`check_shard_space`)."""
    frames, objects, splits = read_curated(curated_dir)
    by_split = build_split_records(frames, objects, splits, raw_dir, read_raw_paths(raw_dir))
    checked = {s: quarantine(by_split[s], progress=progress) for s in SPLITS}
    check_shard_space(Path(out_dir), checked, opts)
    if opts.workers <= 1:
        return {s: write_split(by_split[s], Path(out_dir) / s, s, opts, progress=progress, checked=checked[s])
                for s in SPLITS}
    with shard_pool(opts.workers) as pool:
        return {s: write_split(by_split[s], Path(out_dir) / s, s, opts, progress=progress, pool=pool,
                               checked=checked[s]) for s in SPLITS}


def shard_metrics(manifests: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Counts for DVC metrics: per split and in total; quarantined frames are counted, never hidden."""
    per_split = {
        s: {"samples": m["samples"], "objects": m["objects"], "shards": len(m["shards"]), "bytes": m["bytes"],
            "quarantined": m["quarantined_count"], "quarantined_by_reason": m["quarantined_by_reason"]}
        for s, m in manifests.items()
    }
    total = {k: sum(v[k] for v in per_split.values()) for k in ("samples", "objects", "shards", "bytes",
                                                                  "quarantined")}
    return {"splits": per_split, "total": total}
