"""What a variant needs torch for: its depth codec and its network. The registry itself (what a variant is, the
2D-only and frozen-detector rules) is torch-free and lives in ``pipeline/core/variants.py``."""

from __future__ import annotations

from pipeline.core.variants import Variant


def build_codec(variant: Variant):
    """The variant's depth codec (models.depth.codec), or None for the 2D-only detector."""
    if variant.depth is None:
        return None
    from models.depth.codec import build_codec as build

    return build(variant.depth)


def build_model(variant: Variant, codec=None):
    """YOLOX-Tiny with a depth head sized by the codec (none for 2D only)."""
    from models.network.yolox import build_yolox

    if codec is None and variant.depth is not None:
        codec = build_codec(variant)
    return build_yolox(depth_outputs=codec.num_outputs if codec is not None else 0)
