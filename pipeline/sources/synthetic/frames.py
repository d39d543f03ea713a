"""Per frame: which objects are in view, where, how far, and their rasterised silhouettes.

Shared by the labels and the images so both always describe the same drawing.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from pipeline.sources.synthetic import shapes
from pipeline.sources.synthetic.raster import Patch, prepare, rasterize
from pipeline.sources.synthetic.scene import FPS, FlightPlan, ObjectPlan


@dataclass(frozen=True)
class Drawn:
    obj: ObjectPlan
    patch: Patch
    range_m: float    # the true range (labels may carry another, see labels.range_label)


@dataclass(frozen=True)
class FrameState:
    position: int      # index among the present frames
    frame: int
    time_ns: int
    t: float           # seconds since the flight's first frame
    drawn: tuple[Drawn, ...]


def iter_frames(plan: FlightPlan) -> Iterator[FrameState]:
    cam = plan.camera
    t = (np.asarray(plan.frames, dtype=np.float64) - plan.first_frame) / FPS
    frames = np.asarray(plan.frames)
    tracks = []
    for obj in plan.objects:
        r = obj.range_law(t)
        x, y = obj.path(t)
        visible = obj.in_view(frames, t, r)
        pose = (obj.variant["rotation"], obj.variant["aspect"])
        static = None if obj.kind == "bird" else prepare(shapes.silhouette(obj.kind, obj.variant), *pose)  # birds flap
        tracks.append((obj, r, x, y, visible, static, pose))
    focal = cam.focal_px
    for k, (frame, time_ns) in enumerate(zip(plan.frames, plan.times_ns)):
        drawn = []
        for obj, r, x, y, visible, static, pose in tracks:
            if not visible[k]:
                continue
            shape = static if static is not None else prepare(shapes.silhouette(obj.kind, obj.variant, float(t[k])), *pose)
            patch = rasterize(shape, cx=float(x[k]), cy=float(y[k]), scale_px=focal * obj.size_m / float(r[k]),
                              width=cam.width, height=cam.height)
            if patch is not None:
                drawn.append(Drawn(obj, patch, float(r[k])))
        yield FrameState(k, frame, time_ns, float(t[k]), tuple(drawn))
