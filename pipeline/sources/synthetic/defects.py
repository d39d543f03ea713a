"""Planted label defects: AOT-like annotation errors put into a synthetic tree on purpose, with their truth.

AOT's labels are known to hold glitch runs, sub-10 m ranges, placeholder boxes and a misspelt class (docs/AOT.md);
nobody has counted its overlooked objects, class confusions, loose boxes or id switches. A finder of label errors
can only be measured on errors whose truth is known, so the generator can plant them (params.yaml
``download.synthetic.defects``; off in the default, on in profiles/planted.yaml). Every kind and rate here is an
ASSUMPTION, adjustable, and stated as such in the datasheet -- not a property of AOT.

The defects change labels only: the frames are drawn from the true plan (an overlooked object stays in the image,
a spurious box has nothing under it). :func:`plant` works on one flight's entity list, so the labels-only and the
image runs plant the same defects; its truth rows go to ``planted_defects.csv`` beside the tree (one row per
affected object-frame; the rows of one planted event share its ``defect`` number).
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from pipeline.core.atomic import open_atomic
from pipeline.core.params import ParamsError, config_from_section


class Kind(NamedTuple):
    unit: str          # what the rate is per
    field: str         # the label field it changes: range_m, class, bb or object (the label itself)
    description: str


# The kinds, in the order they are planted (whole tracks first; an object-frame gets at most one defect).
KINDS: dict[str, Kind] = {
    "range_track_scale": Kind("ranged track", "range_m", "every range of the track scaled by 1.6-3x, up or down"),
    "range_track_offset": Kind("ranged track", "range_m", "every range of the track offset by 150-400 m"),
    "range_stretch": Kind("ranged track", "range_m",
                          "the ranges of 5-20 consecutive frames (0.5-2 s) scaled by 1.5-3x or offset by 100-400 m"),
    "class_track": Kind("track of a confusable class", "class",
                        "the whole track renamed to a class annotators confuse it with (Bird / Flock / Airborne, "
                        "Airplane / Helicopter), under a new id"),
    "id_switch": Kind("flight with two tracks labelled together on >= 10 frames", "bb",
                      "for a stretch of the frames both are labelled on, the two tracks' boxes exchanged"),
    "range_frame": Kind("ranged object-frame", "range_m", "one frame's range scaled by 1.5-3x or offset by 100-400 m"),
    "class_frame": Kind("object-frame of a confusable class", "class",
                        "one frame's id renamed to a confusable class (a new id)"),
    "box_shift": Kind("object-frame with a real box", "bb", "the box moved by 1-2 of its sides (at least 10 px)"),
    "box_scale": Kind("object-frame with a real box", "bb", "the box scaled about its centre by 2-3x, up or down"),
    "box_placeholder": Kind("object-frame with a box of 48 px or more", "bb",
                            "the box replaced by a 16 x 16 px placeholder at its centre"),
    "overlooked": Kind("object-frame", "object", "the label removed while the object stays drawn"),
    "spurious": Kind("frame", "object",
                     "a Bird or Airborne box of 8-14 px where nothing is drawn, on 1-3 consecutive frames, new id"),
}
CONFUSED = {"Bird": ("Flock", "Airborne"), "Flock": ("Bird", "Airborne"), "Airborne": ("Bird", "Flock"),
            "Airplane": ("Helicopter",), "Helicopter": ("Airplane",)}
PLACEHOLDER_PX = 16.0
PLACEHOLDER_MIN_SIDE_PX = 48.0    # box_placeholder: only boxes this large (3x the placeholder)
NATURAL_PLACEHOLDERS = ((6.0, 6.0), (16.0, 16.0))
MIN_RANGE_M = 20.0                # a planted range stays above the 10 m rule (which would remove it)
TRUTH_NAME = "planted_defects.csv"
TRUTH_COLUMNS = ("part", "flight_id", "frame", "object_id", "true_object_id", "kind", "defect", "field",
                 "true_value", "planted_value")
_ID_RE = re.compile(r"([A-Za-z]+)([0-9]+)")


@dataclass(frozen=True)
class DefectOptions:
    """params.yaml ``download.synthetic.defects``: the rate of each kind (per its unit, see KINDS) and a seed."""
    seed: int = 0
    range_track_scale: float = 0.0
    range_track_offset: float = 0.0
    range_stretch: float = 0.0
    class_track: float = 0.0
    id_switch: float = 0.0
    range_frame: float = 0.0
    class_frame: float = 0.0
    box_shift: float = 0.0
    box_scale: float = 0.0
    box_placeholder: float = 0.0
    overlooked: float = 0.0
    spurious: float = 0.0

    def rates(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in KINDS}


def defect_options(cfg: Mapping[str, Any] | None, file: str = "params.yaml") -> DefectOptions | None:
    """The section as options (None: no defects); unknown kinds, wrong types and rates outside [0, 1] refused."""
    if cfg is None:
        return None
    where = "download.synthetic.defects"
    if not isinstance(cfg, Mapping):
        raise ParamsError(f"{file}: {where}: expected a mapping of kind -> rate (or null), got {cfg!r}")
    opts = config_from_section(DefectOptions, cfg, where, file=file)
    for kind, rate in opts.rates().items():
        if not 0.0 <= rate <= 1.0:
            raise ParamsError(f"{file}: {where}.{kind}: a rate must lie in [0, 1], got {rate!r}")
    if opts.seed < 0:
        raise ParamsError(f"{file}: {where}.seed: must be a non-negative integer, got {opts.seed!r}")
    return opts


def options_dict(opts: DefectOptions | None) -> dict | None:
    return None if opts is None else asdict(opts)


# ----------------------------------------------------------------------------------------------------- planting

def _class_of(object_id: str) -> tuple[str, int]:
    m = _ID_RE.fullmatch(object_id)
    name = m.group(1)
    return ("Bird" if name.lower() == "bird" else name), int(m.group(2))


def _fmt_box(bb) -> str:
    return " ".join(f"{float(v):g}" for v in bb)


def _fmt_range(r: float) -> str:
    return f"{r:g}"


def _range_of(e: dict) -> float | None:
    r = e["blob"].get("range_distance_m")
    return None if r is None or (isinstance(r, float) and math.isnan(r)) else float(r)


def _inside(left: float, top: float, w: float, h: float, width: int, height: int) -> tuple | None:
    """The box rounded to 0.1 px and moved (not shrunk) inside the frame; None when it cannot fit."""
    w, h = round(min(w, width), 1), round(min(h, height), 1)
    if w < 1.0 or h < 1.0:
        return None
    left = round(min(max(left, 0.0), width - w), 1)
    top = round(min(max(top, 0.0), height - h), 1)
    while left + w > width:
        left = round(left - 0.1, 1)
    while top + h > height:
        top = round(top - 0.1, 1)
    if (w, h) in NATURAL_PLACEHOLDERS:   # a planted box must not read as AOT's own placeholder
        w = round(w - 0.1, 1)
    return left, top, w, h


class _Flight:
    """One flight's entities with the bookkeeping of what was planted where."""

    def __init__(self, entities: list[dict], part: str, width: int, height: int):
        self.entities = entities
        self.part, self.width, self.height = part, width, height
        self.flight_id = entities[0]["flight_id"] if entities else ""
        self.tracks: dict[str, list[int]] = {}
        for i, e in enumerate(entities):
            if "id" in e:
                self.tracks.setdefault(e["id"], []).append(i)
        self.numbers: dict[str, int] = {}
        for oid in self.tracks:
            cls, n = _class_of(oid)
            self.numbers[cls] = max(self.numbers.get(cls, 0), n)
        self.touched: set[int] = set()    # entity indices a defect changed (one defect per object-frame)
        self.removed: set[int] = set()
        self.added: list[dict] = []
        self.truth: list[dict] = []
        self.events = 0

    def new_id(self, cls: str) -> str:
        self.numbers[cls] = self.numbers.get(cls, 0) + 1
        return f"{cls}{self.numbers[cls]}"

    def record(self, e: dict, kind: str, field: str, true_value, planted_value, *, true_id: str | None = None) -> None:
        self.truth.append({"part": self.part, "flight_id": self.flight_id, "frame": int(e["blob"]["frame"]),
                           "object_id": e.get("id"), "true_object_id": true_id or e.get("id"), "kind": kind,
                           "defect": self.events, "field": field, "true_value": true_value,
                           "planted_value": planted_value})

    def start_event(self) -> None:
        self.events += 1


def _range_transform(rng: np.random.Generator, scale: tuple[float, float], offset: tuple[float, float],
                     kind: str | None = None):
    """A range error: scaled (up or down) or offset (up or down), as a function of the true range."""
    if kind is None:
        kind = "scale" if rng.random() < 0.5 else "offset"
    if kind == "scale":
        k = float(rng.uniform(*scale))
        k = k if rng.random() < 0.5 else 1.0 / k
        return lambda r: round(r * k, 1)
    b = float(rng.uniform(*offset)) * (1 if rng.random() < 0.5 else -1)
    return lambda r: round(r + b if r + b >= MIN_RANGE_M else r + abs(b), 1)


def _set_range(fl: _Flight, idx: list[int], kind: str, fn) -> None:
    fl.start_event()
    for i in idx:
        e = fl.entities[i]
        true = _range_of(e)
        planted = fn(true)
        e["blob"]["range_distance_m"] = planted
        fl.record(e, kind, "range_m", _fmt_range(true), _fmt_range(planted))
        fl.touched.add(i)


def _rename(fl: _Flight, idx: list[int], kind: str, new_class: str) -> None:
    fl.start_event()
    new = fl.new_id(new_class)
    for i in idx:
        e = fl.entities[i]
        old = e["id"]
        e["id"] = new
        fl.record(e, kind, "class", _class_of(old)[0], new_class, true_id=old)
        fl.touched.add(i)


def _plant_tracks(fl: _Flight, opts: DefectOptions, rng: np.random.Generator, ranged_ok: set[str]) -> None:
    for oid in sorted(fl.tracks):
        idx = fl.tracks[oid]
        cls = _class_of(oid)[0]
        ranged = oid in ranged_ok and sum(_range_of(fl.entities[i]) is not None for i in idx) >= 10
        choices = []
        if ranged:
            choices += [("range_track_scale", opts.range_track_scale), ("range_track_offset", opts.range_track_offset),
                        ("range_stretch", opts.range_stretch)]
        if cls in CONFUSED:
            choices.append(("class_track", opts.class_track))
        u, acc = rng.random(), 0.0
        for kind, rate in choices:
            acc += rate
            if u < acc:
                break
        else:
            continue
        with_range = [i for i in idx if _range_of(fl.entities[i]) is not None]
        if kind == "range_track_scale":
            _set_range(fl, with_range, kind, _range_transform(rng, (1.6, 3.0), (0, 0), "scale"))
        elif kind == "range_track_offset":
            _set_range(fl, with_range, kind, _range_transform(rng, (0, 0), (150.0, 400.0), "offset"))
        elif kind == "range_stretch":
            n = int(rng.integers(5, min(21, len(with_range) // 2) + 1))
            at = int(rng.integers(1, len(with_range) - n))
            _set_range(fl, with_range[at:at + n], kind, _range_transform(rng, (1.5, 3.0), (100.0, 400.0)))
        else:
            _rename(fl, idx, kind, str(rng.choice(CONFUSED[cls])))


def _plant_switch(fl: _Flight, opts: DefectOptions, rng: np.random.Generator) -> None:
    if opts.id_switch <= 0 or rng.random() >= opts.id_switch:
        return
    frames = {oid: {fl.entities[i]["blob"]["frame"]: i for i in idx if i not in fl.touched}
              for oid, idx in fl.tracks.items()}
    pairs = [(a, b, sorted(set(frames[a]) & set(frames[b]))) for a in sorted(frames) for b in sorted(frames) if a < b]
    pairs = [p for p in pairs if len(p[2]) >= 10]
    if not pairs:
        return
    a, b, common = pairs[int(rng.integers(len(pairs)))]
    # a stretch inside the frames both are labelled on: the ids exchanged at its start and given back at its end
    start = int(rng.integers(len(common) // 5, 2 * len(common) // 5 + 1))
    end = int(rng.integers(3 * len(common) // 5, 4 * len(common) // 5 + 1))
    fl.start_event()
    for f in common[start:end]:
        ea, eb = fl.entities[frames[a][f]], fl.entities[frames[b][f]]
        box_a, box_b = list(ea["bb"]), list(eb["bb"])
        ha, hb = ea["labels"]["is_above_horizon"], eb["labels"]["is_above_horizon"]
        ea["bb"], eb["bb"] = box_b, box_a
        ea["labels"]["is_above_horizon"], eb["labels"]["is_above_horizon"] = hb, ha
        fl.record(ea, "id_switch", "bb", _fmt_box(box_a), _fmt_box(box_b))
        fl.record(eb, "id_switch", "bb", _fmt_box(box_b), _fmt_box(box_a))
        fl.touched.update((frames[a][f], frames[b][f]))


def _shifted(rng, bb, width, height):
    x, y, w, h = bb
    side = max(w, h)
    for _ in range(6):
        d = max(10.0, side * float(rng.uniform(1.0, 2.0)))
        angle = float(rng.uniform(0, 2 * math.pi))
        box = _inside(x + d * math.cos(angle), y + d * math.sin(angle), w, h, width, height)
        if box is not None and math.hypot(box[0] - x, box[1] - y) >= 0.75 * d:
            return box
    return None


def _scaled(rng, bb, width, height):
    x, y, w, h = bb
    k = float(rng.uniform(2.0, 3.0))
    k = k if rng.random() < 0.5 else 1.0 / k
    cx, cy = x + w / 2, y + h / 2
    nw, nh = w * k, h * k
    if min(nw, nh) < 2.0 or nw > width or nh > height:
        return None
    return _inside(cx - nw / 2, cy - nh / 2, nw, nh, width, height)


def _placeholder(bb, width, height):
    x, y, w, h = bb
    cx, cy = x + w / 2, y + h / 2
    left = round(min(max(cx - PLACEHOLDER_PX / 2, 0.0), width - PLACEHOLDER_PX), 1)
    top = round(min(max(cy - PLACEHOLDER_PX / 2, 0.0), height - PLACEHOLDER_PX), 1)
    return left, top, PLACEHOLDER_PX, PLACEHOLDER_PX


def _plant_frames(fl: _Flight, opts: DefectOptions, rng: np.random.Generator, ranged_ok: set[str]) -> None:
    for i, e in enumerate(fl.entities):
        if "id" not in e or i in fl.touched:
            continue
        cls = _class_of(e["id"])[0]
        bb = tuple(e["bb"])
        real = (bb[2], bb[3]) not in NATURAL_PLACEHOLDERS
        choices = []
        if e["id"] in ranged_ok and _range_of(e) is not None:
            choices.append(("range_frame", opts.range_frame))
        if cls in CONFUSED:
            choices.append(("class_frame", opts.class_frame))
        if real:
            choices += [("box_shift", opts.box_shift), ("box_scale", opts.box_scale)]
        if real and max(bb[2], bb[3]) >= PLACEHOLDER_MIN_SIDE_PX:
            choices.append(("box_placeholder", opts.box_placeholder))
        choices.append(("overlooked", opts.overlooked))
        u, acc = rng.random(), 0.0
        for kind, rate in choices:
            acc += rate
            if u < acc:
                break
        else:
            continue
        if kind == "range_frame":
            _set_range(fl, [i], kind, _range_transform(rng, (1.5, 3.0), (100.0, 400.0)))
        elif kind == "class_frame":
            _rename(fl, [i], kind, str(rng.choice(CONFUSED[cls])))
        elif kind == "overlooked":
            fl.start_event()
            fl.record(e, kind, "object", _fmt_box(bb), None)
            fl.removed.add(i)
            fl.touched.add(i)
        else:
            make = {"box_shift": lambda: _shifted(rng, bb, fl.width, fl.height),
                    "box_scale": lambda: _scaled(rng, bb, fl.width, fl.height),
                    "box_placeholder": lambda: _placeholder(bb, fl.width, fl.height)}[kind]
            box = make()
            if box is None:
                continue
            fl.start_event()
            e["bb"] = list(box)
            fl.record(e, kind, "bb", _fmt_box(bb), _fmt_box(box))
            fl.touched.add(i)


def _plant_spurious(fl: _Flight, opts: DefectOptions, rng: np.random.Generator) -> None:
    if opts.spurious <= 0:
        return
    by_frame: dict[int, list[dict]] = {}
    order: list[int] = []
    for e in fl.entities:
        f = e["blob"]["frame"]
        if f not in by_frame:
            by_frame[f] = []
            order.append(f)
        by_frame[f].append(e)
    k = 0
    while k < len(order):
        if rng.random() >= opts.spurious:
            k += 1
            continue
        run = order[k:k + int(rng.integers(1, 4))]
        w, h = (round(float(rng.uniform(8.0, 14.0)), 1) for _ in range(2))
        occupied = [tuple(e["bb"]) for f in run for e in by_frame[f] if "id" in e]
        box = None
        for _ in range(10):
            x, y = float(rng.uniform(0, fl.width - w)), float(rng.uniform(0, fl.height - h))
            if all(x + w + 20 < ox or ox + ow + 20 < x or y + h + 20 < oy or oy + oh + 20 < y
                   for ox, oy, ow, oh in occupied):
                box = _inside(x, y, w, h, fl.width, fl.height)
                break
        if box is None:
            k += len(run)
            continue
        cls = "Bird" if rng.random() < 0.6 else "Airborne"
        oid = fl.new_id(cls)
        fl.start_event()
        for f in run:
            first = by_frame[f][0]
            new = {"time": first["time"], "blob": {"frame": f, "range_distance_m": math.nan}, "id": oid,
                   "bb": list(box), "labels": {"is_above_horizon": 1}, "flight_id": first["flight_id"],
                   "img_name": first["img_name"]}
            fl.added.append(new)
            fl.record(new, "spurious", "object", None, _fmt_box(box))
        k += len(run)


def _stream(opts: DefectOptions, seed: int, part: str, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=[int(seed), int(opts.seed)],
                                                        spawn_key=(zlib.crc32(part.encode()), int(index), 3)))


def plant(entities: list[dict], *, opts: DefectOptions, seed: int, part: str, index: int, width: int, height: int,
          ranged_ok: set[str]) -> tuple[list[dict], list[dict]]:
    """(entities with the defects planted, truth rows) of one flight, a pure function of its arguments.

    ``ranged_ok``: the ids whose ranges may be changed (planned objects without a glitch run: a glitch rule would
    drop the changed ranges). A frame whose every label is removed keeps one entity without ``id``, as AOT does."""
    fl = _Flight([_copy(e) for e in entities], part, width, height)
    rng = _stream(opts, seed, part, index)
    _plant_tracks(fl, opts, rng, ranged_ok)
    _plant_switch(fl, opts, rng)
    _plant_frames(fl, opts, rng, ranged_ok)
    _plant_spurious(fl, opts, rng)
    return _assemble(fl), fl.truth


def _assemble(fl: _Flight) -> list[dict]:
    """The flight's entities frame by frame: the kept labels, then the added ones; a frame left with none keeps
    one entity without ``id`` (AOT's empty frame)."""
    added: dict[int, list[dict]] = {}
    for e in fl.added:
        added.setdefault(e["blob"]["frame"], []).append(e)
    out: list[dict] = []
    k = 0
    while k < len(fl.entities):
        f = fl.entities[k]["blob"]["frame"]
        end = k
        while end < len(fl.entities) and fl.entities[end]["blob"]["frame"] == f:
            end += 1
        kept = [fl.entities[i] for i in range(k, end) if "id" in fl.entities[i] and i not in fl.removed]
        kept += added.get(f, [])
        first = fl.entities[k]
        out += kept or [{"time": first["time"], "blob": {"frame": f}, "flight_id": first["flight_id"],
                         "img_name": first["img_name"]}]
        k = end
    return out


def _copy(e: dict) -> dict:
    out = dict(e)
    out["blob"] = dict(e["blob"])
    if "labels" in e:
        out["labels"] = dict(e["labels"])
    if "bb" in e and e["bb"] is not None:
        out["bb"] = list(e["bb"])
    return out


def write_truth(path, rows: list[dict]) -> None:
    """The truth file: one CSV row per affected object-frame, sorted (same tree -> same bytes)."""
    import csv

    def key(r):
        return (r["part"], r["flight_id"], r["frame"], r["object_id"] or "", r["true_object_id"] or "", r["kind"])

    with open_atomic(path, "w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(TRUTH_COLUMNS)
        for r in sorted(rows, key=key):
            writer.writerow(["" if r[c] is None else r[c] for c in TRUTH_COLUMNS])


def read_truth(path) -> "pl.DataFrame":
    """The truth file as a table (null for an empty value); a missing file or column is one clear error."""
    from pathlib import Path

    import polars as pl

    from pipeline.core.errors import AOTFormatError

    path = Path(path)
    if not path.is_file():
        raise AOTFormatError("no planted-defects truth (generate with download.synthetic.defects set)", file=str(path))
    schema = {c: pl.String for c in TRUTH_COLUMNS} | {"frame": pl.Int64, "defect": pl.Int64}
    df = pl.read_csv(path, schema_overrides=schema)   # an empty cell reads as null
    missing = [c for c in TRUTH_COLUMNS if c not in df.columns]
    if missing:
        raise AOTFormatError(f"not a planted-defects truth: column(s) {', '.join(missing)} missing", file=str(path))
    return df.select(TRUTH_COLUMNS)
