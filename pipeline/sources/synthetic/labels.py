"""Ground-truth entities of one frame, with AOT's labelling habits.

- boxes come from the drawn silhouette; objects smaller than 6 x 6 px get the fixed 6 x 6 box AOT uses;
- planned objects carry their range (rounded to 0.1 m), except the bogus runs below 10 m the plan asks for;
- unplanned objects carry a bare NaN range, or no range key at all;
- ``is_above_horizon``: 1 when the box lies above the horizon line (or no horizon is in view), -1 below,
  0 when the box straddles it;
- a frame with no object in view still has one entity, without ``id`` and ``bb``.
"""

from __future__ import annotations

from pipeline.aot.groundtruth import entity
from pipeline.aot.layout import image_name
from pipeline.sources.synthetic.frames import Drawn, FrameState
from pipeline.sources.synthetic.raster import centroid, tight_box
from pipeline.sources.synthetic.scene import FlightPlan
from pipeline.sources.synthetic.trajectory import Horizon

TINY_BOX_PX = 6.0


def label_box(drawn: Drawn, width: int, height: int) -> tuple[float, float, float, float]:
    left, top, w, h = tight_box(drawn.patch, width, height)
    if w < TINY_BOX_PX and h < TINY_BOX_PX:
        cx, cy = centroid(drawn.patch)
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


def range_label(drawn: Drawn, frame: int) -> float | None:
    obj = drawn.obj
    if not obj.planned:
        return None
    return obj.bogus.get(frame, round(drawn.range_m, 1))


def frame_entities(plan: FlightPlan, state: FrameState) -> list[dict]:
    cam = plan.camera
    name = image_name(state.time_ns, plan.flight_id)
    common = {"time_ns": state.time_ns, "frame": state.frame, "flight_id": plan.flight_id, "img_name": name}
    if not state.drawn:
        return [entity(**common)]
    out = []
    for d in state.drawn:
        box = label_box(d, cam.width, cam.height)
        out.append(entity(**common, object_id=d.obj.object_id, bb=box, range_m=range_label(d, state.frame),
                          range_key=d.obj.range_key, is_above_horizon=horizon_flag(box, plan.horizon, state.t)))
    return out
