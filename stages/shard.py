"""DVC stage ``shard``: curated splits -> ``data/shards/<split>/`` (tar + Parquet shards, manifest.json).

After the splits, ``data/shards/croissant.json`` (Croissant 1.1) and ``data/shards/README.md`` (Hugging Face dataset
card), which record the params sections that shaped the shards. Reads params.yaml ``shard`` (and the provenance
sections of pipeline.export.croissant); writes the count metrics (quarantined frames included) to
``results/metrics/shard.json``. A quarantined frame with ``strict: true`` fails the stage with one clear line.
"""

from __future__ import annotations

import json

from pipeline.core.atomic import write_text_atomic
from pipeline.export.card import write_card
from pipeline.export.croissant import write_croissant
from pipeline.core.params import load_params, section
from pipeline.shards.writer import ShardOptions, shard_dataset, shard_metrics
from stages.common import add_paths, exit_stage, run_stage, stage_parser


def shard(args) -> None:
    opts = ShardOptions.from_params(section("shard", args.params))
    # the manifest stands for the downloaded tree it sits in, which holds the images
    manifests = shard_dataset(args.curated, args.manifest.parent, args.out, opts, progress=True)
    params = load_params(args.params)
    write_croissant(args.out, params)
    write_card(args.out, params)
    metrics = shard_metrics(manifests)
    write_text_atomic(args.metrics_out, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    for split, m in metrics["splits"].items():
        print(f"shard: {split}: {m['samples']} samples, {m['objects']} objects, {m['shards']} shard(s), "
              f"{m['quarantined']} quarantined")


def main(argv: list[str] | None = None) -> int:
    parser = stage_parser("shard", __doc__)
    add_paths(parser, "curated", "manifest", "out", "metrics-out")   # --curated: the folder of the curated tables
    return run_stage("shard", parser, shard, argv)


if __name__ == "__main__":
    exit_stage(main())
