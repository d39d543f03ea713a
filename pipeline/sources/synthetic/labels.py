"""Ground-truth entities of one frame, with AOT's labelling habits.

- boxes come from the drawn silhouette; objects smaller than 6 x 6 px get the fixed 6 x 6 box AOT uses;
- placeholder boxes: AOT labels most far objects with a fixed 6 x 6 or 16 x 16 px box. A box no larger than
  32 px becomes one (6 x 6 up to 8 px, else 16 x 16, centred on the object) with a chance that grows with the
  true range, :func:`placeholder_chance`; the draw is a hash of (flight, object, frame), so labels-only and
  image runs agree;
- planned objects carry their range (rounded to 0.1 m), except the bogus runs below 10 m the plan asks for;
- unplanned objects carry a bare NaN range, or no range key at all;
- ``is_above_horizon``: 1 when the box lies above the horizon line (or no horizon is in view), -1 below,
  0 when the box straddles it;
- a frame with no object in view still has one entity, without ``id`` and ``bb``.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable

import numpy as np

from pipeline.aot.groundtruth import entity
from pipeline.aot.layout import image_name
from pipeline.sources.synthetic.boxes import TINY_BOX_PX, Box, Item, flight_items
from pipeline.sources.synthetic.frames import Drawn, FrameState
from pipeline.sources.synthetic.raster import centroid, tight_box
from pipeline.sources.synthetic.scene import FPS, FlightPlan, ObjectPlan
from pipeline.sources.synthetic.trajectory import Horizon

PLACEHOLDER_SMALL_PX, PLACEHOLDER_LARGE_PX = 6.0, 16.0
# Only boxes up to this size are replaced: at the default's pitch an 11 m aircraft is 32 px at about 700 m, so
# the encounters' own boxes (the detector's training targets) mostly stay true while far ones are placeholders.
PLACEHOLDER_MAX_SIDE_PX = 32.0
PLACEHOLDER_RANGE_M = (100.0, 1000.0)  # chance 0 below, rising linearly to PLACEHOLDER_MAX_CHANCE at the top
PLACEHOLDER_MAX_CHANCE = 0.95      # AOT: 95 % of the planned frames beyond 1 km carry a placeholder box


def placeholder_chance(range_m: float) -> float:
    lo, hi = PLACEHOLDER_RANGE_M
    return PLACEHOLDER_MAX_CHANCE * min(1.0, max(0.0, (range_m - lo) / (hi - lo)))


def _uniform(flight_id: str, object_id: str, frame: int) -> float:
    return zlib.crc32(f"{flight_id}/{object_id}/{frame}".encode()) / 2**32


def placeholder(box: tuple[float, float, float, float], object_id: str, range_m: float, flight_id: str, frame: int,
                width: int, height: int) -> tuple[float, float, float, float]:
    """``box`` or, drawn by chance, the fixed placeholder box of its size class (kept inside the frame)."""
    left, top, w, h = box
    side = max(w, h)
    if side > PLACEHOLDER_MAX_SIDE_PX or _uniform(flight_id, object_id, frame) >= placeholder_chance(range_m):
        return box
    size = PLACEHOLDER_SMALL_PX if side <= 8.0 else PLACEHOLDER_LARGE_PX
    if size > width or size > height:
        return box
    cx, cy = left + w / 2, top + h / 2
    left = round(min(max(cx - size / 2, 0.0), width - size), 1)
    top = round(min(max(cy - size / 2, 0.0), height - size), 1)
    while left + size > width:
        left = round(left - 0.1, 1)
    while top + size > height:
        top = round(top - 0.1, 1)
    return left, top, size, size


def label_box(drawn: Drawn, width: int, height: int) -> tuple[float, float, float, float]:
    return finish_box(tight_box(drawn.patch, width, height), lambda: centroid(drawn.patch), width, height)


def finish_box(tight: Box, centre: Callable[[], tuple[float, float]], width: int, height: int) -> Box:
    """The label box from the tight box of the drawing (``centre``: its centroid, read for tiny boxes only)."""
    left, top, w, h = tight
    if w < TINY_BOX_PX and h < TINY_BOX_PX:
        cx, cy = centre()
        left = min(max(cx - TINY_BOX_PX / 2, 0.0), width - TINY_BOX_PX)
        top = min(max(cy - TINY_BOX_PX / 2, 0.0), height - TINY_BOX_PX)
        w = h = TINY_BOX_PX
    # Round the edges (not the size) so the rounded box stays inside the frame.
    right, bottom = round(left + w, 1), round(top + h, 1)
    left, top = round(left, 1), round(top, 1)
    w, h = round(right - left, 1), round(bottom - top, 1)
    # Float sums of rounded decimals can pass the border by 1e-13; ingest checks x + w <= width exactly.
    if left + w > width:
        w = round(w - 0.1, 1)
    if top + h > height:
        h = round(h - 0.1, 1)
    return left, top, w, h


def horizon_flag(box: tuple[float, float, float, float], horizon: Horizon | None, t: float) -> int:
    if horizon is None:
        return 1
    left, top, w, h = box
    line = float(horizon.y_at(left + w / 2, t))
    if top + h <= line:
        return 1
    if top >= line:
        return -1
    return 0


def range_label(obj: ObjectPlan, range_m: float, frame: int) -> float | None:
    if not obj.planned:
        return None
    return obj.bogus.get(frame, round(range_m, 1))


def frame_entities(plan: FlightPlan, state: FrameState) -> list[dict]:
    """The entities of one frame of the image run (from its drawn patches)."""
    items = [(d.obj, d.range_m, tight_box(d.patch, plan.camera.width, plan.camera.height), _centre(d))
             for d in state.drawn]
    return entities_of(plan, state.frame, state.time_ns, state.t, items)


def _centre(d: Drawn) -> Callable[[], tuple[float, float]]:
    return lambda: centroid(d.patch)


def flight_entities(plan: FlightPlan) -> list[dict]:
    """Every entity of a flight without images (boxes.flight_items): the same entities as frame_entities."""
    t = (np.asarray(plan.frames, dtype=np.float64) - plan.first_frame) / FPS
    out: list[dict] = []
    for k, items in enumerate(flight_items(plan)):
        out += entities_of(plan, plan.frames[k], plan.times_ns[k], float(t[k]), items)
    return out


def entities_of(plan: FlightPlan, frame: int, time_ns: int, t: float, items: list[Item]) -> list[dict]:
    cam = plan.camera
    common = {"time_ns": time_ns, "frame": frame, "flight_id": plan.flight_id,
              "img_name": image_name(time_ns, plan.flight_id)}
    if not items:
        return [entity(**common)]
    out = []
    for obj, range_m, tight, centre in items:
        box = placeholder(finish_box(tight, centre, cam.width, cam.height), obj.object_id, range_m, plan.flight_id,
                          frame, cam.width, cam.height)
        out.append(entity(**common, object_id=obj.object_id, bb=box, range_m=range_label(obj, range_m, frame),
                          range_key=obj.range_key, is_above_horizon=horizon_flag(box, plan.horizon, t)))
    return out
