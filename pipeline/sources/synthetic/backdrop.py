"""The scene behind the objects: a sky gradient with soft drifting clouds, sometimes terrain below a horizon.

Textures are drawn once per flight on a canvas a little larger than the frame; each frame crops it at an
offset that drifts slowly (camera motion), so consecutive frames look like one video.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.sources.synthetic.scene import FlightPlan

# Cloud texture scale (px at AOT's pixel pitch: 108 px is a quarter of the former 432 px default frame), capped at
# half the frame for tiny test cameras.
CLOUD_CELL_PX = 108


@dataclass(frozen=True)
class Backdrop:
    sky: np.ndarray            # (H, 1) float32: the vertical gradient
    clouds: np.ndarray         # (H + pad, W + pad) float32, added to the sky
    terrain: np.ndarray | None  # (H + pad, W + pad) float32 or None without horizon
    drift: tuple[float, float]  # canvas offset in px per frame (x, y)
    pad: int
    mid: float                 # the frame position at which the crop is centred
    haze: float                # brightening of the terrain near the horizon
    noise_sigma: float         # sensor noise, grey levels
    sky_level: float           # the sky's mean grey level: far objects fade towards it


def smooth_noise(rng: np.random.Generator, height: int, width: int, cell: int) -> np.ndarray:
    """Band-limited noise: white noise on a coarse grid, upsampled smoothly; about unit variance."""
    coarse = rng.standard_normal((height // cell + 3, width // cell + 3)).astype(np.float32)
    big = cv2.resize(coarse, ((width // cell + 3) * cell, (height // cell + 3) * cell), interpolation=cv2.INTER_CUBIC)
    return big[cell: cell + height, cell: cell + width]


def make_backdrop(plan: FlightPlan, rng: np.random.Generator) -> Backdrop:
    cam = plan.camera
    h, w = cam.height, cam.width
    n = len(plan.frames) + 32
    drift = (float(rng.uniform(-0.4, 0.4)), float(rng.uniform(-0.15, 0.15)))
    pad = int(math.ceil(max(abs(drift[0]), abs(drift[1])) * n)) + 4
    ch, cw = h + pad, w + pad
    base = float(rng.uniform(150, 215))
    gradient = float(rng.uniform(10, 40))  # brighter towards the horizon
    sky = (base - gradient / 2 + gradient * np.linspace(0, 1, h, dtype=np.float32))[:, None]
    cell = max(8, min(CLOUD_CELL_PX, min(h, w) // 2))   # in pixels: clouds have an angular size, not a frame's
    cover = smooth_noise(rng, ch, cw, cell) + 0.5 * smooth_noise(rng, ch, cw, max(4, cell // 3))
    threshold, gain = float(rng.uniform(0.0, 1.2)), float(rng.uniform(0.3, 0.9))  # low gain: soft edges
    clouds = np.clip((cover - threshold) * gain, 0.0, 1.0) * float(rng.uniform(8, 45))
    terrain = None
    if plan.horizon is not None:
        level = float(rng.uniform(50, 120))
        texture = (smooth_noise(rng, ch, cw, max(6, cell // 2)) * float(rng.uniform(6, 18))
                   + smooth_noise(rng, ch, cw, 3) * float(rng.uniform(2, 7)))
        terrain = (level + texture).astype(np.float32)
    return Backdrop(sky=sky.astype(np.float32), clouds=clouds.astype(np.float32), terrain=terrain, drift=drift, pad=pad,
                    mid=len(plan.frames) / 2,
                    haze=float(rng.uniform(10, 50)), noise_sigma=float(rng.uniform(0.8, 1.6)),
                    sky_level=base + float(clouds.mean()))


def background(bd: Backdrop, plan: FlightPlan, position: int, t: float) -> np.ndarray:
    """The float32 (H, W) background of one frame."""
    cam = plan.camera
    h, w = cam.height, cam.width
    # Centred drift: the offset stays inside [0, pad] over the whole flight.
    ox = min(bd.pad, max(0, int(round(bd.pad / 2 + bd.drift[0] * (position - bd.mid)))))
    oy = min(bd.pad, max(0, int(round(bd.pad / 2 + bd.drift[1] * (position - bd.mid)))))
    img = bd.sky + bd.clouds[oy: oy + h, ox: ox + w]
    if bd.terrain is not None and plan.horizon is not None:
        line = plan.horizon.y_at(np.arange(w, dtype=np.float32) + 0.5, t).astype(np.float32)[None, :]
        below = np.arange(h, dtype=np.float32)[:, None] + 0.5 - line
        ground = bd.terrain[oy: oy + h, ox: ox + w] + bd.haze * np.exp(-np.maximum(below, 0.0) / 25.0)
        mix = np.clip(below + 0.5, 0.0, 1.0)  # a one-pixel soft edge
        img = img + mix * (ground - img)
    return img
