"""The labels-only fast path: every frame's tight boxes of one flight without composing a frame per object.

The boxes must equal the ones the image run derives (:mod:`frames`, :func:`raster.rasterize` then
:func:`raster.tight_box`) to the bit. Most patches lie wholly inside the frame and are small; for those the
per-frame work is batched: one object's frames are stacked as tiles down one tall mask, each polygon is filled
for all tiles in one ``cv2.fillPoly`` call and the mask is downsampled once. That is exact because

- a tile is the patch translated by whole pixels (a multiple of the fixed-point unit), and cv2's fill and
  outline are integer arithmetic on the vertices, so the filled sub-pixels translate with it (no clipping: a
  patch that touches the frame's border, with its 2 px margin, takes the per-frame path);
- tiles share no scan line, so filling several polygons in one call cannot mix them up;
- the 4 x 4 area downsample reads one pixel's own sub-pixels only (4 x 4 is cv2's plain, position-independent
  path; the 2 x 2 one of very big patches stays per frame);
- the box reads only the per-column and per-row maxima of the alpha, and ``u8 -> float32 / 255 * opacity`` is
  monotone, so the maxima can be taken on the downsampled bytes first (zero padding never reaches 0.2).

The other patches (clipped by the frame's border, or big: a close aircraft fills the frame) are filled one by
one exactly as ``rasterize`` fills them, but only strips along the four edges are downsampled, widened until
the first and last column (row) with coverage >= 0.2 is found: the cost follows the perimeter, not the area
(the downsample is block-local, so a strip's pixels equal those of the whole patch). Dots (point sources) go
through :func:`raster.rasterize` as in the image run. tests/test_synthetic.py compares both paths byte for byte.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from pipeline.sources.synthetic import shapes
from pipeline.sources.synthetic.camera import Camera
from pipeline.sources.synthetic.raster import (ALPHA_VISIBLE, BIG_PATCH_PX, DOT_BELOW_PX, ONE, SHIFT, SUPERSAMPLE, Patch, Prepared,
                                               box_from_profiles, centroid, prepare, rasterize, tight_box)
from pipeline.sources.synthetic.scene import FPS, FlightPlan, ObjectPlan

TINY_BOX_PX = 6.0       # boxes smaller than this both ways become a fixed 6 x 6 box around the centroid (labels)
BATCH_MAX_PX = 3_000    # patches up to this many pixels are batched; bigger ones take the edge strips
CHUNK = 96              # frames per tall mask
STRIP_PX = 4            # first width of an edge strip (doubled until it holds the edge)

Box = tuple[float, float, float, float]
# (object, true range, tight box, centroid of the alpha): what the labels read of one drawn object
Item = tuple[ObjectPlan, float, Box, Callable[[], tuple[float, float]]]


def flight_items(plan: FlightPlan) -> list[list[Item]]:
    """Per present frame, the drawn objects in plan order (the same set and order as frames.iter_frames)."""
    t = (np.asarray(plan.frames, dtype=np.float64) - plan.first_frame) / FPS
    per_frame: list[list[Item]] = [[] for _ in range(len(t))]
    for obj in plan.objects:
        for k, item in sorted(_object_items(obj, np.asarray(plan.frames), t, plan.camera).items()):
            per_frame[k].append(item)
    return per_frame


def _shape_at(obj: ObjectPlan, static: Prepared | None, t: float) -> Prepared:
    pose = (obj.variant["rotation"], obj.variant["aspect"])
    return static if static is not None else prepare(shapes.silhouette(obj.kind, obj.variant, t), *pose)


def _object_items(obj: ObjectPlan, frames: np.ndarray, t: np.ndarray, cam: Camera) -> dict[int, Item]:
    r = obj.range_law(t)
    x, y = obj.path(t)
    visible = obj.in_view(frames, t, r)
    pose = (obj.variant["rotation"], obj.variant["aspect"])
    static = None if obj.kind == "bird" else prepare(shapes.silhouette(obj.kind, obj.variant), *pose)  # birds flap
    ks = np.flatnonzero(visible)
    scale = cam.focal_px * obj.size_m / r[ks]   # the same float operations as frames.iter_frames
    out: dict[int, Item] = {}
    per_frame = [int(k) for k, s in zip(ks, scale) if s < DOT_BELOW_PX]
    poly = ks[scale >= DOT_BELOW_PX]
    if len(poly):
        s = scale[scale >= DOT_BELOW_PX]
        shapes_k = [_shape_at(obj, static, float(t[k])) for k in poly] if static is None else None
        pts = np.stack([sh.points for sh in shapes_k]) if shapes_k else static.points[None]
        pix = pts * s[:, None, None] + np.stack([x[poly], y[poly]], axis=1)[:, None, :]
        lo, hi = pix.min(axis=1), pix.max(axis=1)
        x0, y0 = np.floor(lo[:, 0]).astype(np.int64) - 2, np.floor(lo[:, 1]).astype(np.int64) - 2
        x1, y1 = np.ceil(hi[:, 0]).astype(np.int64) + 2, np.ceil(hi[:, 1]).astype(np.int64) + 2
        inside = (x0 >= 0) & (y0 >= 0) & (x1 <= cam.width) & (y1 <= cam.height)
        batch = inside & ((x1 - x0) * (y1 - y0) <= BATCH_MAX_PX)
        structure = shapes_k[0] if shapes_k else static
        for j in np.flatnonzero(~batch):
            k = int(poly[j])
            shape = shapes_k[j] if shapes_k else static
            found = _edge_box(shape, pix[j], max(0, int(x0[j])), max(0, int(y0[j])), min(cam.width, int(x1[j])),
                              min(cam.height, int(y1[j])), cam)
            if found is not None:
                out[k] = (obj, float(r[k]), *found)
        sel = np.flatnonzero(batch)
        for a in range(0, len(sel), CHUNK):
            j = sel[a:a + CHUNK]
            for k, box, centre in _batched(structure, pix[j], x0[j], y0[j], x1[j], y1[j], cam):
                out[int(poly[j[k]])] = (obj, float(r[poly[j[k]]]), box, centre)
    for k in per_frame:
        shape = _shape_at(obj, static, float(t[k]))
        patch = rasterize(shape, cx=float(x[k]), cy=float(y[k]), scale_px=cam.focal_px * obj.size_m / float(r[k]),
                          width=cam.width, height=cam.height)
        if patch is not None:
            out[k] = (obj, float(r[k]), tight_box(patch, cam.width, cam.height), _centroid_of(patch))
    return out


def _edge_box(shape: Prepared, pix: np.ndarray, x0: int, y0: int, x1: int, y1: int, cam: Camera):
    """(tight box, centroid) of one patch as ``rasterize`` + ``tight_box`` give them, or None when not drawn."""
    if x1 <= x0 or y1 <= y0:
        return None
    w, h = x1 - x0, y1 - y0
    ss = SUPERSAMPLE if w * h <= BIG_PATCH_PX else 2
    fixed = np.round(((pix - (x0, y0)) * ss - 0.5) * ONE).astype(np.int32)
    masks = []
    for opacity, members in shape.groups:
        mask = np.zeros((h * ss, w * ss), np.uint8)
        for i in members:  # one call per polygon, as rasterize does
            a, b = shape.slices[i]
            cv2.fillPoly(mask, [fixed[a:b]], 255, cv2.LINE_8, SHIFT)
        masks.append((opacity, mask))

    def profile(columns: bool, lo: int, hi: int) -> np.ndarray:
        """Max alpha of pixel columns (rows) [lo, hi) over all rows (columns)."""
        out = None
        for opacity, mask in masks:
            if columns:
                down = cv2.resize(mask[:, lo * ss:hi * ss], (hi - lo, h), interpolation=cv2.INTER_AREA).max(axis=0)
            else:
                down = cv2.resize(mask[lo * ss:hi * ss, :], (w, hi - lo), interpolation=cv2.INTER_AREA).max(axis=1)
            a = _alpha(down, opacity)
            out = a if out is None else np.maximum(out, a)
        return out

    cols, rows = np.zeros(w, np.float32), np.zeros(h, np.float32)
    for columns, full in ((True, cols), (False, rows)):
        n = len(full)
        first = _search(lambda lo, hi: profile(columns, lo, hi), n, full, from_start=True)
        if first is None:
            return None
        _search(lambda lo, hi: profile(columns, lo, hi), n, full, from_start=False, stop=first)

    def centre() -> tuple[float, float]:
        alpha = None
        for opacity, mask in masks:
            layer = _alpha(cv2.resize(mask, (w, h), interpolation=cv2.INTER_AREA), opacity)
            alpha = layer if alpha is None else np.maximum(alpha, layer)
        return centroid(Patch(x0, y0, alpha))

    box = box_from_profiles(x0, y0, cols, rows, cam.width, cam.height)
    return box, _settled(box, centre)


def _settled(box: Box, centre: Callable[[], tuple[float, float]]) -> Callable[[], tuple[float, float]]:
    """The centroid now if the labels will read it (a tiny box), so no mask outlives its frame."""
    if box[2] < TINY_BOX_PX and box[3] < TINY_BOX_PX:
        value = centre()
        return lambda: value
    return _unread


def _unread() -> tuple[float, float]:
    raise AssertionError("boxes: the centroid of a box of 6 px or more is never read")


def _search(profile, n: int, full: np.ndarray, *, from_start: bool, stop: int | None = None) -> int | None:
    """Fills ``full`` with the profile strip by strip from one end until a value >= 0.2 shows; its index.

    From the end the search need not pass ``stop`` (the first such index, already found from the start)."""
    width = STRIP_PX
    done = 0   # pixels already filled from this end
    limit = n if stop is None else n - stop
    while done < limit:
        span = min(width, limit - done)
        lo, hi = (done, done + span) if from_start else (n - done - span, n - done)
        values = profile(lo, hi)
        full[lo:hi] = values
        hits = np.flatnonzero(values >= ALPHA_VISIBLE)
        if len(hits):
            return lo + int(hits[0] if from_start else hits[-1])
        done += span
        width *= 2
    return None


def _centroid_of(patch: Patch) -> Callable[[], tuple[float, float]]:
    return lambda: centroid(patch)


def _alpha(u8: np.ndarray, opacity: float) -> np.ndarray:
    return u8.astype(np.float32) * (1.0 / 255.0) * opacity   # raster._downsample, then the group's opacity


def _batched(shape: Prepared, pix: np.ndarray, x0, y0, x1, y1, cam: Camera):
    """(index in the chunk, tight box, centroid) of each tile whose silhouette is visible."""
    ss, m = SUPERSAMPLE, len(pix)
    ph, pw = (y1 - y0), (x1 - x0)
    th, tw = int(ph.max()), int(pw.max())
    fixed = np.round(((pix - np.stack([x0, y0], axis=1)[:, None, :]) * ss - 0.5) * ONE).astype(np.int32)
    fixed[:, :, 1] += (np.arange(m, dtype=np.int32) * (th * ss * ONE))[:, None]   # tile j starts at row j * th
    downs, cols, rows = [], None, None
    for opacity, members in shape.groups:
        mask = np.zeros((m * th * ss, tw * ss), np.uint8)
        for i in members:
            a, b = shape.slices[i]
            cv2.fillPoly(mask, list(fixed[:, a:b]), 255, cv2.LINE_8, SHIFT)
        down = cv2.resize(mask, (tw, m * th), interpolation=cv2.INTER_AREA).reshape(m, th, tw)
        downs.append((opacity, down))
        c, r = _alpha(down.max(axis=1), opacity), _alpha(down.max(axis=2), opacity)
        cols = c if cols is None else np.maximum(cols, c)
        rows = r if rows is None else np.maximum(rows, r)
    seen = np.flatnonzero((cols >= ALPHA_VISIBLE).any(axis=1))
    boxes = _boxes_from_profiles(x0[seen], y0[seen], cols[seen], rows[seen], cam.width, cam.height)
    for j, box in zip(seen.tolist(), boxes):
        yield j, box, _settled(box, _tile_centroid(downs, j, int(x0[j]), int(y0[j]), int(ph[j]), int(pw[j])))


def _boxes_from_profiles(x0, y0, cols: np.ndarray, rows: np.ndarray, width: int, height: int) -> list[Box]:
    """raster.box_from_profiles for many tiles at once, the same float64 operations in the same order."""
    def edges(start, profile):
        hit = profile >= ALPHA_VISIBLE
        first = hit.argmax(axis=1)
        last = profile.shape[1] - 1 - hit[:, ::-1].argmax(axis=1)
        at = np.arange(len(profile))
        lo = (start + first) + 1.0 - np.minimum(1.0, profile[at, first].astype(np.float64))
        hi = (start + last) + np.minimum(1.0, profile[at, last].astype(np.float64))
        return lo, hi

    left, right = edges(x0, cols)
    top, bottom = edges(y0, rows)
    left, top = np.maximum(0.0, left), np.maximum(0.0, top)
    right, bottom = np.minimum(float(width), right), np.minimum(float(height), bottom)
    return list(zip(left.tolist(), top.tolist(), (right - left).tolist(), (bottom - top).tolist()))


def _tile_centroid(downs, j: int, x0: int, y0: int, h: int, w: int) -> Callable[[], tuple[float, float]]:
    """The centroid of tile ``j``'s alpha rebuilt at the patch's own shape (so its float sums run alike)."""
    def centre() -> tuple[float, float]:
        alpha = None
        for opacity, down in downs:
            layer = _alpha(np.ascontiguousarray(down[j, :h, :w]), opacity)
            alpha = layer if alpha is None else np.maximum(alpha, layer)
        return centroid(Patch(x0, y0, alpha))
    return centre
