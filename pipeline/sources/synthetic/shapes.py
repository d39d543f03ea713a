"""Class silhouettes in object units: the object's size axis spans [-0.5, 0.5] (1 unit = its physical size).

A silhouette is a list of ``(polygon, opacity)`` parts, polygons as (N, 2) float arrays with y pointing down.
``draw_variant`` draws the per-instance shape parameters (proportions, view) once per object, so that one
object keeps one shape and its apparent size scales with 1 / range only.
"""

from __future__ import annotations

import math

import numpy as np

KINDS = ("airplane", "helicopter", "bird", "flock", "drone", "other")
Part = tuple[np.ndarray, float]


def ellipse(cx: float, cy: float, rx: float, ry: float, n: int = 20) -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.stack([cx + rx * np.cos(a), cy + ry * np.sin(a)], axis=1)


def _poly(*pts: tuple[float, float]) -> np.ndarray:
    return np.asarray(pts, dtype=np.float64)


def draw_variant(kind: str, rng: np.random.Generator) -> dict:
    """Per-instance proportions and view of one object (plain floats, so plans pickle and compare)."""
    if kind == "airplane":  # planform seen obliquely: ``aspect`` squashes the fuselage axis
        return {"length": rng.uniform(0.65, 0.95), "chord": rng.uniform(0.10, 0.17), "sweep": rng.uniform(0.0, 0.1),
                "aspect": rng.uniform(0.3, 1.0), "rotation": rng.uniform(-0.35, 0.35)}
    if kind == "helicopter":  # side view: ``yaw`` foreshortens the body, the rotor disc keeps its diameter
        return {"yaw": rng.uniform(0.35, 1.0), "body": rng.uniform(0.85, 1.15), "aspect": 1.0,
                "rotation": rng.uniform(-0.15, 0.15)}
    if kind == "bird":
        return {"flap_hz": rng.uniform(2.0, 5.0), "flap_phase": rng.uniform(0, 2 * math.pi),
                "aspect": rng.uniform(0.7, 1.0), "rotation": rng.uniform(-0.4, 0.4)}
    if kind == "flock":
        n = int(rng.integers(5, 21))
        pts = rng.uniform(-0.5, 0.5, size=(n, 2)) * [1.0, rng.uniform(0.3, 0.8)]
        pts[0], pts[1] = (-0.5, 0.0), (0.5, 0.0)  # the flock's size axis is spanned by its outermost birds
        return {"birds": pts.round(4).tolist(), "bird_rel": rng.uniform(0.02, 0.05), "aspect": 1.0,
                "rotation": rng.uniform(-0.5, 0.5)}
    if kind == "drone":
        return {"aspect": rng.uniform(0.25, 0.9), "rotation": rng.uniform(-0.2, 0.2)}
    if kind == "other":  # Airborne: a balloon or an irregular blob
        if rng.random() < 0.5:
            return {"form": "balloon", "aspect": 1.0, "rotation": rng.uniform(-0.1, 0.1)}
        return {"form": "blob", "radii": rng.uniform(0.3, 0.5, size=9).round(4).tolist(), "aspect": 1.0,
                "rotation": rng.uniform(-math.pi, math.pi)}
    raise ValueError(f"unknown silhouette kind {kind!r} (known: {', '.join(KINDS)})")


def silhouette(kind: str, v: dict, t: float = 0.0) -> list[Part]:
    """The parts of one object at time ``t`` seconds (only birds change with time: they flap)."""
    return _BUILDERS[kind](v, t)


def _airplane(v: dict, t: float) -> list[Part]:
    half_len, fw, c, s = v["length"] / 2, 0.07, v["chord"], v["sweep"]
    fuselage = _poly((0, -half_len), (fw / 2, -half_len + 0.06), (fw / 2, half_len), (-fw / 2, half_len),
                     (-fw / 2, -half_len + 0.06))
    yw = -0.1 * half_len
    right = _poly((0, yw), (0.5, yw + s), (0.5, yw + s + 0.45 * c), (0, yw + c))
    left = right * [-1, 1]
    yt = half_len - 0.1
    tail = _poly((-0.16, yt + 0.03), (0, yt), (0.16, yt + 0.03), (0.16, yt + 0.08), (-0.16, yt + 0.08))
    return [(fuselage, 1.0), (right, 1.0), (left, 1.0), (tail, 1.0)]


def _helicopter(v: dict, t: float) -> list[Part]:
    k, b = v["yaw"], v["body"]
    body = ellipse(-0.06 * k, 0.03, 0.21 * k * b, 0.11 * b)
    boom = _poly((0.05 * k, -0.02), (0.47 * k, -0.05), (0.47 * k, -0.025), (0.05 * k, 0.03))
    fin = _poly((0.43 * k, -0.04), (0.47 * k, -0.17), (0.5 * k, -0.17), (0.49 * k, -0.02))
    mast = _poly((-0.08, -0.14), (-0.04, -0.14), (-0.04, -0.07), (-0.08, -0.07))
    skid = _poly((-0.26 * k, 0.16 * b), (0.12 * k, 0.16 * b), (0.12 * k, 0.185 * b), (-0.26 * k, 0.185 * b))
    # The blurred rotor disc, edge-on: a thin bar of the full diameter in every side view.
    rotor = _poly((-0.5, -0.16), (0.5, -0.16), (0.5, -0.13), (-0.5, -0.13))
    return [(body, 1.0), (boom, 1.0), (fin, 1.0), (mast, 1.0), (skid, 1.0), (rotor, 0.7)]


def _bird(v: dict, t: float) -> list[Part]:
    h = 0.2 * math.sin(2 * math.pi * v["flap_hz"] * t + v["flap_phase"])
    wing = _poly((0.03, 0.0), (0.24, -0.6 * h - 0.04), (0.5, h), (0.24, -0.6 * h + 0.01), (0.03, 0.06))
    body = ellipse(0.0, 0.03, 0.07, 0.035, n=12)
    return [(wing, 1.0), (wing * [-1, 1], 1.0), (body, 1.0)]


def _flock(v: dict, t: float) -> list[Part]:
    r = v["bird_rel"]
    return [(ellipse(x, y, r, 0.5 * r, n=8), 1.0) for x, y in v["birds"]]


def _drone(v: dict, t: float) -> list[Part]:
    arm = _poly((-0.33, -0.30), (-0.30, -0.33), (0.33, 0.30), (0.30, 0.33))
    parts = [(arm, 1.0), (arm * [-1, 1], 1.0), (_poly((-0.08, -0.08), (0.08, -0.08), (0.08, 0.08), (-0.08, 0.08)), 1.0)]
    parts += [(ellipse(sx * 0.36, sy * 0.36, 0.14, 0.14, n=16), 0.6) for sx in (-1, 1) for sy in (-1, 1)]
    return parts


def _other(v: dict, t: float) -> list[Part]:
    if v["form"] == "balloon":
        envelope = ellipse(0.0, -0.1, 0.36, 0.4, n=24)
        basket = _poly((-0.06, 0.38), (0.06, 0.38), (0.06, 0.5), (-0.06, 0.5))
        ropes = _poly((-0.2, 0.2), (-0.05, 0.38), (0.05, 0.38), (0.2, 0.2), (0.18, 0.2), (0.04, 0.36), (-0.04, 0.36),
                      (-0.18, 0.2))
        return [(envelope, 1.0), (basket, 1.0), (ropes, 1.0)]
    radii = np.asarray(v["radii"])
    a = np.linspace(0, 2 * math.pi, len(radii), endpoint=False)
    blob = np.stack([radii * np.cos(a), radii * np.sin(a)], axis=1)
    return [(blob, 1.0)]


_BUILDERS = {"airplane": _airplane, "helicopter": _helicopter, "bird": _bird, "flock": _flock, "drone": _drone,
             "other": _other}
