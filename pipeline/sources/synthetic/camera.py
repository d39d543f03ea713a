"""The synthetic camera: a pinhole whose default keeps AOT's pixel size on a smaller, narrower frame.

AOT's camera is 2448 x 2048 px over 67.8 x 56.8 degrees, about 0.48 mrad per pixel. The default crops
320 x 268 px at that pitch (about 8.9 x 7.4 degrees, AOT's 2448:2048 aspect): objects have AOT-like pixel sizes
(a 10 m aircraft at 700 m is about 30 px wide) and the frame is the detector's input as it is: 320 px is the
default ``train.input_size``, so the letterbox ratio is exactly 1 and the smallest objects (birds of 4-6 px)
reach the network without being downscaled. The price is a narrower view: close aircraft (an 11 m one nearer
than about 150 m) overflow the crop and are labelled with boxes clipped at the border.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pipeline.aot.facts import AOT_HEIGHT_PX, AOT_HFOV_DEG, AOT_VFOV_DEG, AOT_WIDTH_PX

# Degrees per pixel of the real camera (about 0.48 mrad).
AOT_DEG_PER_PX_X = AOT_HFOV_DEG / AOT_WIDTH_PX
AOT_DEG_PER_PX_Y = AOT_VFOV_DEG / AOT_HEIGHT_PX

# The default training input is 320 px square: the width fits it exactly, the height keeps AOT's aspect
# (320 x 2048 / 2448 = 267.7 -> 268), so a letterbox to 320 does not resize the frame at all.
DEFAULT_WIDTH, DEFAULT_HEIGHT = 320, 268
DEFAULT_HFOV_DEG = round(DEFAULT_WIDTH * AOT_DEG_PER_PX_X, 2)   # 8.86
DEFAULT_VFOV_DEG = round(DEFAULT_HEIGHT * AOT_DEG_PER_PX_Y, 2)  # 7.43


def aot_pitch_fov(width: int, height: int) -> tuple[float, float]:
    """(hfov, vfov) in degrees of a ``width`` x ``height`` crop at AOT's pixel pitch."""
    return round(width * AOT_DEG_PER_PX_X, 2), round(height * AOT_DEG_PER_PX_Y, 2)


@dataclass(frozen=True)
class Camera:
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    hfov_deg: float = DEFAULT_HFOV_DEG
    vfov_deg: float = DEFAULT_VFOV_DEG

    def __post_init__(self):
        if not (isinstance(self.width, int) and isinstance(self.height, int)) or self.width < 32 or self.height < 32:
            raise ValueError(f"camera size {self.width}x{self.height}: width and height must be integers >= 32")
        for name in ("hfov_deg", "vfov_deg"):
            fov = getattr(self, name)
            if not 0.5 <= fov <= 120.0:
                raise ValueError(f"camera {name}={fov}: must lie in [0.5, 120] degrees")

    @property
    def fx(self) -> float:
        return (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        return (self.height / 2) / math.tan(math.radians(self.vfov_deg) / 2)

    @property
    def focal_px(self) -> float:
        """One focal length for object scale (pixels are square at the default; the mean otherwise)."""
        return 0.5 * (self.fx + self.fy)

    def pixels(self, size_m: float, range_m: float) -> float:
        """Apparent extent in pixels of ``size_m`` seen at ``range_m`` (pinhole, fronto-parallel)."""
        return self.focal_px * size_m / range_m
