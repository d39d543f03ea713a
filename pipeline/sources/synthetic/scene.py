"""The plan of one flight: frames and times, the objects with their sizes and paths, the horizon, and the
label quirks of the real ground truth (frames not starting at 0, gaps, ``BIrd`` ids, missing range keys,
glitch runs of bogus planned ranges, and the planned object's label gaps of 1-3 frames that make AOT's empty
frames inside an encounter).

Cameras: part1 and part2 are camera 0, part3 is camera 1, mounted about 57 degrees to the right of camera 0.
A camera-1 flight either is its own or re-records a camera-0 flight (:func:`camera1_view`): the same flight
id, frame numbers and planned objects with the same range per frame (one GPS track), but its own timestamps
(tens of ms off camera 0's: the cameras are not synchronised), its own view of the planned object (a path of
its own in its frame, or not in view at all), its own unplanned objects (ids numbered per camera), horizon and
label glitches.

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
UNPLANNED_RANGE_M = {"Bird": (40, 400), "Flock": (200, 1500), "Airborne": (80, 1500), "Airplane": (1500, 6000)}
# AOT.md: at most one object per flight is planned, most planned labels are helicopters, and every drone is a
# planned one (a few flights). So the unplanned traffic has no drones.
NO_PLANNED = 0.07              # flights without a planned object
# AOT's planned labels: 1.14 M of 1.37 M are helicopters (83 %), the rest airplanes but for 4 k drones (kept at 4 %
# here so that a tree has some). A short flight keeps its planned object within 700 m most of the time whatever its
# speed, so the partial set's label mix follows these flight weights (60 s flights favoured the slow helicopters).
PLANNED_WEIGHTS = {"Helicopter": 0.8, "Airplane": 0.16, "Drone": 0.04}
UNPLANNED_WEIGHTS = {"Bird": 0.41, "Airborne": 0.24, "Airplane": 0.21, "Flock": 0.14}
KIND = {"Airplane": "airplane", "Helicopter": "helicopter", "Bird": "bird", "Flock": "flock", "Drone": "drone",
        "Airborne": "other"}
TONE = {"Airplane": (30, 110), "Helicopter": (30, 110), "Bird": (20, 90), "Flock": (30, 90), "Drone": (20, 80),
        "Airborne": (20, 230)}
PLANNED_SPEED_MS = {"Airplane": (25.0, 55.0), "Helicopter": (8.0, 30.0), "Drone": (4.0, 15.0)}
CLOSEST_M = (12.0, 320.0)      # closest approach, log-uniform: every planned fly-by can make an encounter
CROSSING_CLOSEST_M = (60.0, 320.0)  # ... of a crossing one (its closest point lies inside the window)
EDGE_RANGE_M = 320.0           # an approach ends (a recession starts) up to this far away (_lead_s)
MAX_PLANNED_RANGE_M = 3000.0   # beyond this the planned aircraft is not labelled (out of sight)
# Glitch runs (AOT.md): a planned object's range label jumps between ~0 m and ~1.2 km, 20+ steps in a row.
GLITCH_BLOCKS = (22, 34)       # alternating low/high blocks in one run (each block boundary is a glitch step)
GLITCH_BLOCK_FRAMES = (1, 3)   # frames per block
GLITCH_LOW_M = (0.5, 9.5)
GLITCH_HIGH_M = (1100.0, 1300.0)
# Chance of a glitch run on a planned object (besides every part's showcase). AOT has 7 runs in 4,154 flights; the
# tree has far more so that the rule is exercised, about 10 of them in the 84 flights of the default (its 24
# flights of 60 s had about as many at 0.3): a run takes up to 100 frames, most of a 16 s flight's encounter.
GLITCH_CHANCE = 0.1
# Flights of at least this many frames may have one long gap of 4-8 frames (the showcase always does): the
# default's 16 s flights (160 frames) keep the quirk.
LONG_GAP_MIN_FRAMES = 150
# The planned object's label gaps (AOT.md: inside an encounter, a frame where the planned object has a gap of up
# to 3 frames and nothing else is labelled is selected with no object). AOT publishes no rate: an assumption. In a
# gap the object is not drawn either (it drops out of view), so a gap is an empty frame, not an overlooked label.
DROPOUT_GAPS = (2, 6)          # tries per planned object (integers in [lo, hi)); a try that lands badly is skipped
DROPOUT_FRAMES = (1, 2)        # frames per gap (inclusive): a frame step of at most 3, so no encounter is split
CAMERA1_YAW_DEG = 57.0         # camera 1 (part3) looks this far to the right of camera 0
CAMERA1_IN_VIEW = 0.6          # chance that camera 1 sees a re-recorded flight's planned object at all
CAMERA1_OFFSET_MS = (10, 90)   # |camera 1 time - camera 0 time| of the same frame number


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
    hidden: tuple[int, ...] = ()                 # frames where the object is neither drawn nor labelled (a gap)

    @property
    def kind(self) -> str:
        return KIND[self.cls]

    @property
    def max_range_m(self) -> float:
        return MAX_PLANNED_RANGE_M if self.planned else math.inf

    def in_view(self, frames: np.ndarray, t: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Per frame: drawn (and labelled) -- inside its time window and range, and not in one of its gaps."""
        visible = (t >= self.t_in) & (t <= self.t_out) & (r <= self.max_range_m)
        return visible & ~np.isin(frames, self.hidden) if self.hidden else visible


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
    """Seed of one flight (stream 0: the plan, 1: the image noise, 2: the label gaps), independent of how flights
    meet workers."""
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
        if n >= LONG_GAP_MIN_FRAMES and (showcase or rng.random() < 0.25):  # splits an encounter inside one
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
    closest = _loguniform(rng, *(CROSSING_CLOSEST_M if style == "crossing" else CLOSEST_M))
    speed = float(rng.uniform(*PLANNED_SPEED_MS[cls]))
    lead = _lead_s(rng, closest, speed)
    t_closest = {"approaching": t_out + lead, "receding": t_in - lead,
                 "crossing": t_in + rng.uniform(0.3, 0.7) * span}[style]
    law = RangeLaw("flyby", closest, speed, float(t_closest))
    return ObjectPlan(object_id=f"{cls}1", cls=cls, planned=True, size_m=_size(rng, SIZE_M[cls]),
                      variant=shapes.draw_variant(KIND[cls], rng), t_in=t_in, t_out=t_out, range_law=law,
                      path=_path(rng, cam, t_in, t_out, crossing=style == "crossing"),
                      tone=float(rng.uniform(*TONE[cls])))


def _lead_s(rng: np.random.Generator, closest_m: float, speed_ms: float) -> float:
    """Seconds from the window's near edge to the closest approach (outside the window): a short flight records a
    slice of a longer fly-by that ends (or starts) up to EDGE_RANGE_M away, so its ranges spread over the 0-700 m
    bins as AOT's two-minute sequences do instead of piling up near the closest point; the slice still reaches
    within 330 m, so it can make a valid encounter."""
    edge = float(rng.uniform(closest_m, max(closest_m, EDGE_RANGE_M)))
    return math.sqrt(max(0.0, edge * edge - closest_m * closest_m)) / speed_ms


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
    """A glitch run, as the real labels have them: over consecutive labelled frames of the object, the range
    label alternates between blocks of bogus values below 10 m and of ~1.2 km (frame -> label, m)."""
    t = (np.asarray(plan_frames) - first) / FPS
    seen = [f for f, ti, r in zip(plan_frames, t, obj.range_law(t))
            if obj.t_in <= ti <= obj.t_out and r <= MAX_PLANNED_RANGE_M]
    blocks = [int(rng.integers(GLITCH_BLOCK_FRAMES[0], GLITCH_BLOCK_FRAMES[1] + 1))
              for _ in range(int(rng.integers(*GLITCH_BLOCKS)))]
    while len(blocks) > 2 and sum(blocks) + 2 > len(seen):  # a short flight: a shorter run
        blocks.pop()
    if len(seen) < sum(blocks) + 2:
        return {}
    at = int(rng.integers(1, len(seen) - sum(blocks)))
    out: dict = {}
    for b, n in enumerate(blocks):
        lo, hi = GLITCH_LOW_M if b % 2 == 0 else GLITCH_HIGH_M
        for f in seen[at: at + n]:
            out[f] = round(float(rng.uniform(lo, hi)), 1)
        at += n
    return out


def plan_flight(seed: int, part: str, index: int, seconds: float, camera: Camera, flight_id: str) -> FlightPlan:
    showcase = index == 0
    rng = np.random.default_rng(flight_seed(seed, part, index))
    n = max(1, int(round(seconds * FPS)))
    duration = (n - 1) / FPS
    first, frames, times = _frames(rng, n, showcase)

    planned = _planned_class(rng, showcase, part)
    t_min = 0.1 * duration if showcase else 0.0  # showcase: nothing in the first tenth, so empty-frame entities
    objects = [] if planned is None else [_planned(rng, camera, planned, duration, t_min)]
    objects += _unplanned_objects(rng, camera, duration, t_min, showcase, planned)
    objects = _with_glitches(rng, objects, frames, first, showcase)
    objects = _with_dropouts(np.random.default_rng(flight_seed(seed, part, index, stream=2)), objects, frames, first)
    return FlightPlan(part=part, index=index, flight_id=flight_id, camera=camera, first_frame=first,
                      frames=tuple(frames), times_ns=tuple(times), objects=tuple(sorted(objects, key=lambda o: o.object_id)),
                      horizon=_horizon(rng, camera, showcase), visibility_m=float(rng.uniform(3000.0, 10000.0)))


def _planned_class(rng, showcase: bool, part: str) -> str | None:
    """The class of the flight's one planned object (its id is ``<class>1``), or None: no planned object. The
    showcase of an even part flies the rare planned drone, so that a tree of two parts or more always has one."""
    if showcase:
        return "Drone" if part_number(part) % 2 == 0 else "Helicopter"
    if rng.random() < NO_PLANNED:
        return None
    names = list(PLANNED_WEIGHTS)
    weights = np.asarray([PLANNED_WEIGHTS[c] for c in names])
    return str(rng.choice(names, p=weights / weights.sum()))


def _unplanned_objects(rng, camera: Camera, duration: float, t_min: float, showcase: bool,
                       planned: str | None) -> list[ObjectPlan]:
    """The unplanned traffic one camera sees, ids numbered in this camera's labels. The planned object keeps
    ``<class>1`` (in both cameras' labels), so unplanned ids of its class start at 2; those of any other class
    start at 1: an unplanned ``Airplane1`` beside a planned ``Helicopter1`` (AOT: planned is not tied to the name).
    The showcase has one: without a range key at all."""
    bird_spelling = "BIrd" if showcase or rng.random() < 0.25 else "Bird"
    names = list(UNPLANNED_WEIGHTS)
    weights = np.asarray([UNPLANNED_WEIGHTS[c] for c in names])
    unplanned_classes = ["Bird", "Airplane"] if showcase else list(
        rng.choice(names, size=int(rng.integers(0, 4)), p=weights / weights.sum()))
    counters = {} if planned is None else {planned: 1}
    objects = []
    for cls in unplanned_classes:
        counters[cls] = counters.get(cls, 0) + 1
        obj = _unplanned(rng, camera, str(cls), counters[cls], duration, t_min, bird_spelling)
        if showcase and cls == "Airplane":
            obj = replace(obj, range_key=False)
        objects.append(obj)
    return objects


def _with_glitches(rng, objects: list[ObjectPlan], frames: list[int], first: int, showcase: bool) -> list[ObjectPlan]:
    return [replace(o, bogus=_bogus_run(rng, o, frames, first))
            if o.planned and (showcase or rng.random() < GLITCH_CHANCE) else o for o in objects]


def _with_dropouts(rng, objects: list[ObjectPlan], frames: list[int], first: int) -> list[ObjectPlan]:
    """The planned object's label gaps: DROPOUT_GAPS gaps of DROPOUT_FRAMES frames each, among its visible frames,
    each between two present neighbours one frame away (so the frame step across a gap stays within the
    encounter rule's 3) and never at the track's first or last two frames. Drawn from the flight's own stream,
    so the rest of the plan does not depend on them."""
    out = []
    for o in objects:
        if not o.planned:
            out.append(o)
            continue
        t = (np.asarray(frames) - first) / FPS
        seen = [f for f, ti, r in zip(frames, t, o.range_law(t)) if o.t_in <= ti <= o.t_out and r <= o.max_range_m]
        hidden: set[int] = set()
        for _ in range(int(rng.integers(*DROPOUT_GAPS))):
            n = int(rng.integers(DROPOUT_FRAMES[0], DROPOUT_FRAMES[1] + 1))
            if len(seen) < n + 6:
                break
            at = int(rng.integers(2, len(seen) - n - 2))
            # a gap only where the neighbours are present and contiguous (no missing frame beside it), and not
            # next to another gap
            if seen[at + n] - seen[at - 1] == n + 1 and not hidden & set(range(seen[at - 1], seen[at + n] + 1)):
                hidden.update(seen[at:at + n])
        out.append(replace(o, hidden=tuple(sorted(hidden))) if hidden else o)
    return out


def _horizon(rng, camera: Camera, showcase: bool) -> Horizon | None:
    if not (showcase or rng.random() < 0.45):
        return None
    return Horizon(y0=float(rng.uniform(0.55, 0.92) * camera.height), amp=float(rng.uniform(0, 0.04) * camera.height),
                   period_s=float(rng.uniform(6.0, 20.0)), phase=float(rng.uniform(0, 2 * math.pi)),
                   tilt=float(rng.uniform(-0.06, 0.06)), width=camera.width)


def camera1_view(source: FlightPlan, seed: int, part: str, index: int) -> FlightPlan:
    """The camera-1 recording (``part``, ``index``) of the camera-0 flight ``source`` (see the module doc)."""
    rng = np.random.default_rng(flight_seed(seed, part, index))
    camera = source.camera
    showcase = index == 0
    offset = int(rng.integers(*CAMERA1_OFFSET_MS)) * 1_000_000 * (1 if rng.random() < 0.5 else -1)
    jitter = rng.integers(-2_000_000, 2_000_001, size=len(source.times_ns))
    times = [t + offset + int(j) for t, j in zip(source.times_ns, jitter)]
    duration = (source.frames[-1] - source.first_frame) / FPS
    objects = []
    for o in source.objects:
        if not o.planned or not (showcase or rng.random() < CAMERA1_IN_VIEW):
            continue  # unplanned objects are the other camera's; this camera misses the planned one
        span = o.t_out - o.t_in
        t_in = o.t_in + float(rng.uniform(0.0, 0.5)) * span
        t_out = t_in + float(rng.uniform(0.4, 1.0)) * (o.t_out - t_in)
        objects.append(replace(o, t_in=t_in, t_out=t_out, bogus={}, hidden=(),
                               path=_path(rng, camera, t_in, t_out, crossing=rng.random() < 0.5)))
    t_min = 0.1 * duration if showcase else 0.0
    planned = next((o.cls for o in source.objects if o.planned), None)   # its id is reserved in this camera too
    objects += _unplanned_objects(rng, camera, duration, t_min, showcase, planned)
    objects = _with_glitches(rng, objects, list(source.frames), source.first_frame, showcase=False)
    objects = _with_dropouts(np.random.default_rng(flight_seed(seed, part, index, stream=2)), objects,
                             list(source.frames), source.first_frame)
    return FlightPlan(part=part, index=index, flight_id=source.flight_id, camera=camera,
                      first_frame=source.first_frame, frames=source.frames, times_ns=tuple(times),
                      objects=tuple(sorted(objects, key=lambda o: o.object_id)), horizon=_horizon(rng, camera, showcase),
                      visibility_m=float(rng.uniform(3000.0, 10000.0)))
