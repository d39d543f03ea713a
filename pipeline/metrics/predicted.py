"""The ground truth of the frames that were predicted: a split's curated frames less the ones the shard stage
quarantined (``data/shards/<split>/manifest.json``). Used by ``evaluate@`` and by the validation during training."""

from __future__ import annotations

from pathlib import Path

from pipeline.core.errors import AOTFormatError
from pipeline.metrics.groundtruth import GroundTruth, load_groundtruth
from pipeline.shards.manifest import read_manifest


def predicted_groundtruth(curated: Path, shards_dir: Path, split: str) -> tuple[GroundTruth, int]:
    """(ground truth of the predicted frames, number of quarantined frames left out)."""
    manifest = read_manifest(shards_dir / split)
    quarantined = {q["key"] for q in manifest.get("quarantined") or []}
    gt = load_groundtruth(curated, split, exclude=quarantined)
    if len(gt.keys) != int(manifest["samples"]):
        raise AOTFormatError(
            f"split {split!r}: {len(gt.keys)} curated frames less {len(quarantined)} quarantined, but the shard "
            f"manifest has {manifest['samples']} samples (shards and curated labels disagree: rerun the shard stage)",
            file=str(shards_dir / split / "manifest.json"))
    return gt, len(quarantined)
