"""Silhouette -> anti-aliased alpha patch in frame pixels, and the tight box of what was drawn.

Labels and images share this one rasterisation: the labels-only mode draws the same patches (cheap, they are
small) without composing frames, so its ground truth is byte-identical to the one written with images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.sources.synthetic.shapes import Part

SHIFT = 4                 # cv2 fixed-point bits: vertices at 1/16 px
ONE = 1 << SHIFT
DOT_BELOW_PX = 2.5        # objects smaller than this render as one blurred dot (a point source)
DOT_RADIUS_PX = 0.8
SUPERSAMPLE = 4           # sub-pixels per pixel side when measuring coverage
BIG_PATCH_PX = 250_000    # above this many pixels (an aircraft filling the frame) 2 x 2 sub-pixels suffice
ALPHA_VISIBLE = 0.2       # a pixel belongs to the box when the silhouette covers at least this much of it


@dataclass(frozen=True)
class Patch:
    x0: int
    y0: int
    alpha: np.ndarray  # float32 (h, w) in [0, 1]


@dataclass(frozen=True)
class Prepared:
    """A posed silhouette flattened once: all vertices in one array (object units, already rotated and
    foreshortened), so each frame only scales and shifts them."""

    points: np.ndarray                            # (N, 2)
    slices: tuple[tuple[int, int], ...]           # where each polygon lies in ``points``
    groups: tuple[tuple[float, tuple[int, ...]], ...]  # (opacity, polygon indices), drawn one mask per opacity


def prepare(parts: list[Part], rotation: float, aspect: float) -> Prepared:
    """Flattens the parts and applies the view: ``aspect`` squashes the y axis, then a rotation in the image."""
    pts = np.concatenate([p for p, _ in parts])
    c, s = math.cos(rotation), math.sin(rotation)
    x, y = pts[:, 0], pts[:, 1] * aspect
    posed = np.stack([c * x - s * y, s * x + c * y], axis=1)
    ends = np.cumsum([len(p) for p, _ in parts]).tolist()
    slices = tuple(zip([0] + ends[:-1], ends))
    opacities = sorted({op for _, op in parts})
    groups = tuple((op, tuple(i for i, (_, o) in enumerate(parts) if o == op)) for op in opacities)
    return Prepared(posed, slices, groups)


def rasterize(shape: Prepared, *, cx: float, cy: float, scale_px: float, width: int, height: int) -> Patch | None:
    """Draws the silhouette scaled to ``scale_px`` pixels per object unit at centre (cx, cy); None when off-frame."""
    dot = scale_px < DOT_BELOW_PX  # a point source: a faint dot whose strength grows with its size in pixels
    if dot:
        r = DOT_RADIUS_PX + 1.0
        lo_x, hi_x, lo_y, hi_y = cx - r, cx + r, cy - r, cy + r
    else:
        pix = shape.points * scale_px + (cx, cy)
        lo_x, lo_y = pix.min(axis=0)
        hi_x, hi_y = pix.max(axis=0)
    x0, y0 = max(0, math.floor(lo_x) - 2), max(0, math.floor(lo_y) - 2)
    x1, y1 = min(width, math.ceil(hi_x) + 2), min(height, math.ceil(hi_y) + 2)
    if x1 <= x0 or y1 <= y0:
        return None
    # Exact-ish coverage: fill at ``ss`` x resolution without anti-aliasing, then average the sub-pixels
    # (cv2's own anti-aliased fill spreads every edge by about 0.6 px, which would bias small boxes).
    ss = SUPERSAMPLE if (y1 - y0) * (x1 - x0) <= BIG_PATCH_PX else 2
    size = ((y1 - y0) * ss, (x1 - x0) * ss)
    if dot:
        mask = np.zeros(size, np.uint8)
        centre = (int(round((cx - x0) * ss * ONE)), int(round((cy - y0) * ss * ONE)))
        cv2.circle(mask, centre, int(round(DOT_RADIUS_PX * ss * ONE)), 255, -1, cv2.LINE_8, SHIFT)
        strength = min(1.0, 0.35 + scale_px / DOT_BELOW_PX)
        alpha = _downsample(mask, x1 - x0, y1 - y0) * strength
    else:
        # Sub-pixel (i, j) covers [i, i+1) and cv2 fills the sub-pixel centres, hence the half-sub-pixel offset.
        fixed = np.round(((pix - (x0, y0)) * ss - 0.5) * ONE).astype(np.int32)
        alpha = None
        for opacity, members in shape.groups:
            mask = np.zeros(size, np.uint8)
            for i in members:  # one call per polygon: overlapping parts unite instead of cancelling
                a, b = shape.slices[i]
                cv2.fillPoly(mask, [fixed[a:b]], 255, cv2.LINE_8, SHIFT)
            layer = _downsample(mask, x1 - x0, y1 - y0) * opacity
            alpha = layer if alpha is None else np.maximum(alpha, layer)
    if not (alpha >= ALPHA_VISIBLE).any():
        return None
    return Patch(x0, y0, alpha)


def _downsample(mask: np.ndarray, width: int, height: int) -> np.ndarray:
    return cv2.resize(mask, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) * (1.0 / 255.0)


def tight_box(patch: Patch, width: int, height: int) -> tuple[float, float, float, float]:
    """[left, top, width, height] of the drawn silhouette, edges refined by the border pixels' coverage."""
    return box_from_profiles(patch.x0, patch.y0, patch.alpha.max(axis=0), patch.alpha.max(axis=1), width, height)


def box_from_profiles(x0: int, y0: int, cols: np.ndarray, rows: np.ndarray, width: int,
                      height: int) -> tuple[float, float, float, float]:
    """The tight box from the per-column and per-row maxima of a patch's alpha (all that the box reads)."""
    ci = np.flatnonzero(cols >= ALPHA_VISIBLE)
    ri = np.flatnonzero(rows >= ALPHA_VISIBLE)
    left = x0 + ci[0] + 1.0 - min(1.0, float(cols[ci[0]]))
    right = x0 + ci[-1] + min(1.0, float(cols[ci[-1]]))
    top = y0 + ri[0] + 1.0 - min(1.0, float(rows[ri[0]]))
    bottom = y0 + ri[-1] + min(1.0, float(rows[ri[-1]]))
    left, top = max(0.0, float(left)), max(0.0, float(top))
    right, bottom = min(float(width), float(right)), min(float(height), float(bottom))
    return left, top, right - left, bottom - top


def centroid(patch: Patch) -> tuple[float, float]:
    """Coverage-weighted centre in frame coordinates (pixel centres at +0.5)."""
    a = patch.alpha
    total = float(a.sum())
    ys, xs = np.indices(a.shape)
    return patch.x0 + 0.5 + float((xs * a).sum()) / total, patch.y0 + 0.5 + float((ys * a).sum()) / total
