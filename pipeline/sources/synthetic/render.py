"""One 8-bit grayscale frame: background, objects composited with their alpha, sensor noise, PNG bytes."""

from __future__ import annotations

import math

import cv2
import numpy as np

from pipeline.sources.synthetic.backdrop import Backdrop, background
from pipeline.sources.synthetic.frames import FrameState
from pipeline.sources.synthetic.scene import FlightPlan

# zlib level 1 with the RLE strategy: on noisy sky frames both smaller and about twice as fast as the defaults.
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]


def render_frame(plan: FlightPlan, bd: Backdrop, state: FrameState, rng: np.random.Generator) -> np.ndarray:
    img = background(bd, plan, state.position, state.t)
    for d in state.drawn:
        p = d.patch
        h, w = p.alpha.shape
        region = img[p.y0: p.y0 + h, p.x0: p.x0 + w]
        # Haze: far objects fade towards the sky, so contrast also falls with range.
        fade = math.exp(-d.range_m / plan.visibility_m)
        tone = bd.sky_level + (d.obj.tone - bd.sky_level) * fade
        region += p.alpha * (tone - region)
    img += rng.standard_normal(img.shape, dtype=np.float32) * bd.noise_sigma
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def encode_png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img, PNG_PARAMS)
    if not ok:
        raise RuntimeError("cv2.imencode failed to encode a PNG frame")
    return buf.tobytes()
