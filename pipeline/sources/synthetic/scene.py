"""The plan of one flight: frames and times, the objects with their sizes and paths, the horizon, and the
label quirks of the real ground truth (frames not starting at 0, gaps, ``BIrd`` ids, missing range keys,
bogus planned ranges below 10 m).

Everything is drawn from one generator seeded per flight, so a plan is a pure function of (seed, part, index).
The first flight of every part is a showcase that carries every quirk, so even a tiny tree has them all.
"""

from __future__ import annotations

import hashlib
import math
import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.aot.layout import validate_part
from pipeline.sources.synthetic import shapes
from pipeline.sources.synthetic.camera import Camera
from pipeline.sources.synthetic.trajectory import Horizon, ImagePath, RangeLaw

FPS = 10.0
FRAME_NS = 100_000_000
# Physical size (m) of each class: nominal and relative per-instance spread (uniform).
SIZE_M = {"Airplane": (11.0, 0.2), "Helicopter": (11.0, 0.2), "Bird": (0.7, 0.4), "Flock": (25.0, 0.5),
          "Drone": (0.6, 0.4), "Airborne": (2.0, 0.6)}
UNPLANNED_AIRPLANE_SIZE_M = (25.0, 0.4)   # the far, unplanned traffic (airliners)
# Unplanned objects carry no range; they still need a true one to be drawn (log-uniform bounds, m).
UNPLANNED_RANGE_M = {"Bird": (40, 400), "Flock": (200, 1500), "Drone": (30, 300), "Airborne": (80, 1500),
                     "Airplane": (1500, 6000)}
UNPLANNED_WEIGHTS = {"Bird": 0.35, "Airborne": 0.2, "Airplane": 0.18, "Drone": 0.15, "Flock": 0.12}
KIND = {"Airplane": "airplane", "Helicopter": "helicopter", "Bird": "bird", "Flock": "flock", "Drone": "drone",
        "Airborne": "other"}
TONE = {"Airplane": (30, 110), "Helicopter": (30, 110), "Bird": (20, 90), "Flock": (30, 90), "Drone": (20, 80),
        "Airborne": (20, 230)}
PLANNED_SPEED_MS = {"Airplane": (25.0, 55.0), "Helicopter": (8.0, 30.0)}
CLOSEST_M = (12.0, 320.0)      # closest approach, log-uniform: every planned fly-by can make an encounter
MAX_PLANNED_RANGE_M = 3000.0   # beyond this the planned aircraft is not labelled (out of sight)
BOGUS_MIN_TRUE_M = 100.0       # bogus labels (< 10 m) go on frames where the aircraft is far away


@dataclass(frozen=True)
class ObjectPlan:
    object_id: str
    cls: str
    planned: bool
    size_m: float
    variant: dict
    t_in: float
    t_out: float
    range_law: RangeLaw
    path: ImagePath
    tone: float
    range_key: bool = True                       # False: the label has no range_distance_m at all
    bogus: dict = field(default_factory=dict)    # frame -> bogus range label (m), for planned objects

    @property
    def kind(self) -> str:
        return KIND[self.cls]

    @property
    def max_range_m(self) -> float:
        return MAX_PLANNED_RANGE_M if self.planned else math.inf


@dataclass(frozen=True)
class FlightPlan:
    part: str
    index: int
    flight_id: str
    camera: Camera
    first_frame: int
    frames: tuple[int, ...]       # present frames (gaps removed)
    times_ns: tuple[int, ...]
    objects: tuple[ObjectPlan, ...]
    horizon: Horizon | None
    visibility_m: float           # haze: contrast halves roughly every 0.7 x visibility

    def seconds(self, frame: int) -> float:
        return (frame - self.first_frame) / FPS


def part_number(part: str) -> int:
    validate_part(part)
    return int(part[4:])


def flight_seed(seed: int, part: str, index: int, stream: int = 0) -> np.random.SeedSequence:
    """Seed of one flight (stream 0: the plan, 1: the image noise), independent of how flights meet workers."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(zlib.crc32(part.encode()), int(index), int(stream)))


def flight_id_for(seed: int, part: str, index: int) -> str:
    return hashlib.md5(f"aotdepth-synthetic/{int(seed)}/{part}/{int(index)}".encode()).hexdigest()


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _frames(rng: np.random.Generator, n: int, showcase: bool) -> tuple[int, list[int], list[int]]:
    """First frame (not 0), the present frames (a few gaps of 1-2 frames, sometimes a long one) and times."""
    first = int(rng.integers(1, 31))
    t_start = 1_550_000_000_000_000_000 + int(rng.integers(0, 80_000_000)) * 1_000_000_000 + int(rng.integers(0, 10**9))
    jitter = rng.integers(-2_000_000, 2_000_001, size=n)
    missing: set[int] = set()
    if n >= 20:
        for _ in range(int(rng.integers(1, 4)) if n >= 50 else 1):
            at = int(rng.integers(5, n - 5))
            missing.update(range(at, at + (1 if rng.random() < 0.75 else 2)))
        if n >= 200 and (showcase or rng.random() < 0.25):  # splits an encounter when it falls inside one
            at = int(rng.integers(20, n - 20))
            missing.update(range(at, at + int(rng.integers(4, 9))))
    kept = [k for k in range(n) if k not in missing]
    frames = [first + k for k in kept]
    times = [t_start + k * FRAME_NS + int(jitter[k]) for k in kept]
    return first, frames, times


def _path(rng: np.random.Generator, cam: Camera, t_in: float, t_out: float, crossing: bool) -> ImagePath:
    w, h = cam.width, cam.height
    start = (rng.uniform(0.15, 0.85) * w, rng.uniform(0.15, 0.85) * h)
    if crossing:  # from one side of the frame to the other
        side = -1.0 if start[0] > w / 2 else 1.0
        end = (start[0] + side * rng.uniform(0.3, 0.6) * w, rng.uniform(0.15, 0.85) * h)
    else:
        end = (start[0] + rng.uniform(-0.15, 0.15) * w, start[1] + rng.uniform(-0.15, 0.15) * h)
    end = (float(np.clip(end[0], 0.12 * w, 0.88 * w)), float(np.clip(end[1], 0.12 * h, 0.88 * h)))
    return ImagePath(start=(float(start[0]), float(start[1])), end=end, t_in=t_in, t_out=t_out,
                     wobble=(float(rng.uniform(0.005, 0.025) * w), float(rng.uniform(0.005, 0.025) * h)),
                     period_s=float(rng.uniform(4.0, 12.0)), phase=float(rng.uniform(0, 2 * math.pi)))


def _size(rng: np.random.Generator, nominal_spread: tuple[float, float]) -> float:
    nominal, spread = nominal_spread
    return float(nominal * rng.uniform(1 - spread, 1 + spread))


def _planned(rng, cam, cls: str, duration: float, t_min: float) -> ObjectPlan:
    t_in = t_min + (float(rng.uniform(0, 0.15) * duration) if rng.random() < 0.4 else 0.0)
    t_out = duration - float(rng.uniform(0, 0.15) * duration) if rng.random() < 0.4 else duration
    style = ("approaching", "receding", "crossing")[int(rng.integers(0, 3))]
    span = t_out - t_in
    t_closest = {"approaching": t_out - rng.uniform(0, 0.12) * span, "receding": t_in + rng.uniform(0, 0.12) * span,
                 "crossing": t_in + rng.uniform(0.3, 0.7) * span}[style]
    law = RangeLaw("flyby", _loguniform(rng, *CLOSEST_M), float(rng.uniform(*PLANNED_SPEED_MS[cls])), float(t_closest))
    return ObjectPlan(object_id=f"{cls}1", cls=cls, planned=True, size_m=_size(rng, SIZE_M[cls]),
                      variant=shapes.draw_variant(KIND[cls], rng), t_in=t_in, t_out=t_out, range_law=law,
                      path=_path(rng, cam, t_in, t_out, crossing=style == "crossing"),
                      tone=float(rng.uniform(*TONE[cls])))


def _unplanned(rng, cam, cls: str, number: int, duration: float, t_min: float, bird_spelling: str) -> ObjectPlan:
    length = min(duration - t_min, float(rng.uniform(2.0, 20.0)))
    t_in = t_min + float(rng.uniform(0, max(0.0, duration - t_min - length)))
    r0 = _loguniform(rng, *UNPLANNED_RANGE_M[cls])
    law = RangeLaw("drift", r0, float(rng.uniform(-0.2, 0.2) * r0 / max(length, 1.0)), t_in, floor_m=0.5 * r0)
    name = bird_spelling if cls == "Bird" else cls
    size = UNPLANNED_AIRPLANE_SIZE_M if cls == "Airplane" else SIZE_M[cls]
    return ObjectPlan(object_id=f"{name}{number}", cls=cls, planned=False, size_m=_size(rng, size),
                      variant=shapes.draw_variant(KIND[cls], rng), t_in=t_in, t_out=t_in + length, range_law=law,
                      path=_path(rng, cam, t_in, t_in + length, crossing=rng.random() < 0.6),
                      tone=float(rng.uniform(*TONE[cls])), range_key=rng.random() >= 0.15)


def _bogus_run(rng, obj: ObjectPlan, plan_frames: list[int], first: int) -> dict:
    """A short run of frames whose range label is a bogus value below 10 m while the aircraft is far."""
    t = (np.asarray(plan_frames) - first) / FPS
    far = [f for f, ti, r in zip(plan_frames, t, obj.range_law(t))
           if obj.t_in <= ti <= obj.t_out and BOGUS_MIN_TRUE_M < r <= MAX_PLANNED_RANGE_M]
    if not far:
        return {}
    at = int(rng.integers(0, len(far)))
    run = far[at: at + int(rng.integers(2, 9))]
    return {f: round(float(rng.uniform(0.5, 9.5)), 1) for f in run}


def plan_flight(seed: int, part: str, index: int, seconds: float, camera: Camera, flight_id: str) -> FlightPlan:
    showcase = index == 0
    rng = np.random.default_rng(flight_seed(seed, part, index))
    n = max(1, int(round(seconds * FPS)))
    duration = (n - 1) / FPS
    first, frames, times = _frames(rng, n, showcase)

    u = rng.random()
    if showcase:
        planned_classes = ["Airplane", "Helicopter"]
    elif u < 0.07:
        planned_classes = []
    elif u < 0.2:
        planned_classes = ["Airplane", "Helicopter"]
    else:  # most planned labels are helicopters (AOT.md)
        planned_classes = ["Helicopter"] if rng.random() < 0.6 else ["Airplane"]
    t_min = 0.1 * duration if showcase else 0.0  # showcase: nothing in the first tenth, so empty-frame entities
    objects = [_planned(rng, camera, cls, duration, t_min) for cls in planned_classes]

    bird_spelling = "BIrd" if showcase or rng.random() < 0.25 else "Bird"
    names = list(UNPLANNED_WEIGHTS)
    weights = np.asarray([UNPLANNED_WEIGHTS[c] for c in names])
    unplanned_classes = ["Bird", "Drone"] if showcase else list(
        rng.choice(names, size=int(rng.integers(0, 4)), p=weights / weights.sum()))
    counters = {"Airplane": 1}  # Airplane1 is the planned aircraft; unplanned traffic starts at Airplane2
    for cls in unplanned_classes:
        counters[cls] = counters.get(cls, 0) + 1
        obj = _unplanned(rng, camera, str(cls), counters[cls], duration, t_min, bird_spelling)
        if showcase and cls == "Drone":
            obj = replace(obj, range_key=False)
        objects.append(obj)

    objects = [replace(o, bogus=_bogus_run(rng, o, frames, first))
               if o.planned and (showcase or rng.random() < 0.3) else o for o in objects]

    horizon = None
    if showcase or rng.random() < 0.45:
        horizon = Horizon(y0=float(rng.uniform(0.55, 0.92) * camera.height), amp=float(rng.uniform(0, 0.04) * camera.height),
                          period_s=float(rng.uniform(6.0, 20.0)), phase=float(rng.uniform(0, 2 * math.pi)),
                          tilt=float(rng.uniform(-0.06, 0.06)), width=camera.width)
    return FlightPlan(part=part, index=index, flight_id=flight_id, camera=camera, first_frame=first,
                      frames=tuple(frames), times_ns=tuple(times), objects=tuple(sorted(objects, key=lambda o: o.object_id)),
                      horizon=horizon, visibility_m=float(rng.uniform(3000.0, 10000.0)))
