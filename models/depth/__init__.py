"""Depth heads' mathematics: encodings, losses, bin classification, ordinal regression and the codec that the
detector calls (build_codec). Bin interpolation, which the evaluation also runs, lives in pipeline.interpolation
(numpy only)."""

from models.depth.codec import DepthCodec, build_codec

__all__ = ["DepthCodec", "build_codec"]
