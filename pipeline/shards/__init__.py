"""Shards of the curated splits: WebDataset tars, Parquet twins, manifests, quarantine, and the reader.

Modules: ``records`` (curated tables -> samples), ``quarantine`` (PNG header check), ``tarwriter``
(deterministic tar), ``parquet`` (Parquet shards), ``manifest`` (manifest.json), ``writer`` (one split end to
end), ``reader`` (samples for training, label tables for figures).
"""

from pipeline.shards.reader import Sample, iter_samples, read_split_index, read_split_objects
from pipeline.shards.records import SPLITS, SampleRecord, build_split_records, read_curated, read_raw_paths
from pipeline.shards.writer import ShardOptions, write_split

__all__ = [
    "SPLITS", "Sample", "SampleRecord", "ShardOptions", "build_split_records", "iter_samples", "read_curated",
    "read_raw_paths", "read_split_index", "read_split_objects", "write_split",
]
