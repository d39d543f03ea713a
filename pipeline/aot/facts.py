"""Facts of the real AOT dataset that the project compares with or falls back to (docs/AOT.md): the camera's frame
and field of view, the frame rate and the sequences' length and count. One place: the synthetic camera, the
suspects queue's focal length and the datasheet's comparison read them here."""

from __future__ import annotations

AOT_WIDTH_PX, AOT_HEIGHT_PX = 2448, 2048     # every AOT frame
AOT_HFOV_DEG, AOT_VFOV_DEG = 67.8, 56.8      # the camera's field of view (about 0.48 mrad per pixel)
AOT_FPS = 10.0
AOT_SEQUENCE_S = 120                         # a sequence is about 120 s (1,198-1,200 frames)
AOT_FLIGHTS = {"part1": 1311, "part2": 1312, "part3": 1531}
