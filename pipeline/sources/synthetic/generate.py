"""Writes a complete synthetic AOT tree: per part the ground truth, the valid encounters and the frames, and the
download manifest over all of it.

Flights are built in a process pool (each from its own seed, so the bytes do not depend on ``workers``); the
main process streams each part's ``groundtruth.json`` flight by flight (a 434 MiB file never sits in memory)
and derives the valid encounters from exactly the entities it wrote, by the official rule.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import shutil
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from itertools import groupby
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from pipeline.core.atomic import open_atomic, write_bytes_atomic, write_text_atomic
from pipeline.aot.encounters import MAX_RANGE_M, derive_encounters, rows_from_entities, write_encounters
from pipeline.aot.groundtruth import FILE_METADATA, FlightMeta, write_groundtruth
from pipeline.aot.layout import GROUNDTRUTH_JSON, PART_RE, VALID_ENCOUNTERS_JSON, image_key, imagesets_key, validate_part
from pipeline.core.hashing import md5_file
from pipeline.sources.manifest import MANIFEST_NAME, write_manifest
from pipeline.sources.synthetic.backdrop import make_backdrop
from pipeline.sources.synthetic.camera import DEFAULT_HEIGHT, DEFAULT_HFOV_DEG, DEFAULT_VFOV_DEG, DEFAULT_WIDTH, Camera
from pipeline.sources.synthetic.defects import TRUTH_NAME, DefectOptions, defect_options, options_dict, plant, write_truth
from pipeline.sources.synthetic.frames import iter_frames
from pipeline.sources.synthetic.labels import flight_entities, frame_entities
from pipeline.sources.synthetic.render import encode_png, render_frame
from pipeline.sources.synthetic.scene import CAMERA1_YAW_DEG, camera1_view, flight_id_for, flight_seed, plan_flight

DEFAULT_PARTS = ("part1", "part2", "part3")
DEFAULT_WORKERS = 2
# Written first into ``out``: a later run may replace a tree that carries it, never anything else.
MARKER = ".aotdepth-synthetic"


@dataclass(frozen=True)
class FlightTask:
    seed: int
    part: str
    index: int
    flight_id: str
    seconds: float
    camera: Camera
    images: bool
    out: str
    source: tuple[str, int] | None = None   # a camera-1 re-recording: the (part, index) of the camera-0 flight
    defects: DefectOptions | None = None    # planted label defects (defects.py); None: the labels as drawn


@dataclass(frozen=True)
class FlightResult:
    part: str
    meta: FlightMeta
    entities_json: str     # the flight's entity list as groundtruth.json writes it
    encounter_rows: list   # its labels that can enter an encounter (range <= the rule's maximum)
    files: list[dict]      # manifest rows of the frames written
    truth: list[dict]      # the planted defects' truth rows (empty without defects)


def build_flight(task: FlightTask) -> FlightResult:
    """Plans one flight, labels every frame and (with images) renders and writes its PNGs."""
    if task.source is None:
        plan = plan_flight(task.seed, task.part, task.index, task.seconds, task.camera, task.flight_id)
    else:
        src_part, src_index = task.source
        source = plan_flight(task.seed, src_part, src_index, task.seconds, task.camera, task.flight_id)
        plan = camera1_view(source, task.seed, task.part, task.index)
    entities: list[dict] = []
    files: list[dict] = []
    if task.images:
        rng = np.random.default_rng(flight_seed(task.seed, task.part, task.index, stream=1))
        backdrop = make_backdrop(plan, rng)
        folder = Path(task.out) / task.part / "Images" / task.flight_id
        folder.mkdir(parents=True, exist_ok=True)
        for state in iter_frames(plan):
            entities.extend(frame_entities(plan, state))
            data = encode_png(render_frame(plan, backdrop, state, rng))
            key = image_key(task.part, task.flight_id, state.time_ns)
            write_bytes_atomic(Path(task.out) / key, data)
            files.append({"key": key, "size": len(data), "etag": None, "md5": hashlib.md5(data).hexdigest(),
                          "path": key, "verified": True})
    else:
        entities = flight_entities(plan)   # batched boxes, the same labels (boxes.py)
    # Encoded here, in the worker (write_groundtruth writes the text as it is), and only rows within the rule's range
    # can enter an encounter (derive_encounters drops the rest first). The encounters come from the true labels: the
    # partial set's selection does not depend on planted defects, so every defect in its frames reaches curation.
    rows = [row for row in rows_from_entities(entities) if row.range_m is not None and row.range_m <= MAX_RANGE_M]
    truth: list[dict] = []
    if task.defects is not None:
        # ranges of planned objects only, and none inside a glitch run's track (the glitch rule drops those)
        ranged_ok = {o.object_id for o in plan.objects if o.planned and not o.bogus}
        entities, truth = plant(entities, opts=task.defects, seed=task.seed, part=task.part, index=task.index,
                                width=task.camera.width, height=task.camera.height, ranged_ok=ranged_ok)
    meta = FlightMeta(task.flight_id, number_of_frames=len(plan.frames), width=task.camera.width,
                      height=task.camera.height)
    return FlightResult(task.part, meta, json.dumps(entities), rows, files, truth)


CAMERA1_PART = "part3"   # AOT's part3 is camera 1; the other parts are camera 0
RERECORD_EVERY = 2       # every 2nd camera-1 flight re-records a camera-0 one (AOT: 716 of part3's 1,531)


def camera_of(part: str) -> int:
    return 1 if part == CAMERA1_PART else 0


def plan_tasks(out: Path, *, seed: int, parts: Sequence[str], flights: int, seconds: float, camera: Camera,
               images: bool, defects: DefectOptions | None = None) -> list[FlightTask]:
    """Flights spread evenly over the parts (earlier parts take the remainder), ordered by part then index.

    Camera-0 parts share no flight id (as in AOT). In camera 1's part, flights 0, 2, 4, ... re-record the
    camera-0 flights in turn (part1's first, part2's first, part1's second, ...) under their flight ids; the
    others are flights of their own. Without a camera-0 part every camera-1 flight is its own.
    """
    counts = [flights // len(parts) + (1 if p < flights % len(parts) else 0) for p in range(len(parts))]
    tasks = []
    for part, count in zip(parts, counts):
        if camera_of(part) == 1:
            continue
        tasks += [FlightTask(seed, part, i, flight_id_for(seed, part, i), seconds, camera, images, str(out),
                             defects=defects) for i in range(count)]
    camera0 = sorted(tasks, key=lambda t: (t.index, t.part))  # interleaved: part1 0, part2 0, part1 1, ...
    for part, count in zip(parts, counts):
        if camera_of(part) != 1:
            continue
        for index in range(count):
            k = index // RERECORD_EVERY
            if index % RERECORD_EVERY == 0 and k < len(camera0):
                src = camera0[k]
                tasks.append(FlightTask(seed, part, index, src.flight_id, seconds, camera, images, str(out),
                                        source=(src.part, src.index), defects=defects))
            else:
                tasks.append(FlightTask(seed, part, index, flight_id_for(seed, part, index), seconds, camera, images,
                                        str(out), defects=defects))
    order = {p: i for i, p in enumerate(parts)}
    return sorted(tasks, key=lambda t: (order[t.part], t.index))


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)  # one process per core already


def _run(tasks: list[FlightTask], workers: int) -> Iterator[FlightResult]:
    """Results in task order, from a spawn pool (no fork of the caller's threads) or in-process."""
    if workers <= 1 or len(tasks) <= 1:
        yield from map(build_flight, tasks)
        return
    with multiprocessing.get_context("spawn").Pool(min(workers, len(tasks)), initializer=_init_worker) as pool:
        yield from pool.imap(build_flight, tasks)


def _prepare_out(out: Path, settings: dict[str, Any]) -> None:
    """Replaces an earlier synthetic tree (its parts and manifest); refuses to touch any other non-empty folder."""
    if out.exists() and any(out.iterdir()):
        if not (out / MARKER).is_file():
            raise FileExistsError(
                f"{out}: folder is not empty and holds no {MARKER} (not a synthetic tree); refusing to overwrite it")
        for child in sorted(out.iterdir()):
            if child.is_dir() and PART_RE.fullmatch(child.name):
                shutil.rmtree(child)
        (out / MANIFEST_NAME).unlink(missing_ok=True)
        (out / TRUTH_NAME).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / MARKER, json.dumps(settings, sort_keys=True) + "\n")


def _validate(seed: int, parts: Sequence[str], flights: int, seconds: float, workers: int) -> None:
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed {seed!r}: must be a non-negative integer")
    if not parts:
        raise ValueError("parts: at least one part is needed (for example part1,part2)")
    for part in parts:
        validate_part(part)
    if len(set(parts)) != len(parts):
        raise ValueError(f"parts {list(parts)}: a part is listed twice")
    if not isinstance(flights, int) or flights < len(parts):
        raise ValueError(f"flights {flights!r}: need an integer of at least one flight per part ({len(parts)})")
    if not seconds > 0:
        raise ValueError(f"seconds {seconds!r}: must be positive")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers {workers!r}: must be a positive integer")


def generate(
    out: str | Path,
    *,
    seed: int,
    parts: Iterable[str] = DEFAULT_PARTS,
    flights: int,
    seconds: float,
    images: bool = True,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    hfov_deg: float = DEFAULT_HFOV_DEG,
    vfov_deg: float = DEFAULT_VFOV_DEG,
    workers: int = DEFAULT_WORKERS,
    defects: Mapping[str, Any] | None = None,
    progress: bool = True,
) -> None:
    """Writes the tree under ``out`` (see the module doc); same arguments -> byte-identical files.

    ``flights`` counts all parts together; ``seconds`` is each flight's length at 10 Hz; ``images=False`` writes
    the ground truth and encounters only (the manifest then lists the ImageSets files alone). ``defects``
    (params.yaml ``download.synthetic.defects``, defects.py): plants label defects and writes their truth to
    ``planted_defects.csv`` beside the tree (not in the manifest: it is no AOT file); None plants none.
    """
    out = Path(out)
    parts = list(parts)
    _validate(seed, parts, flights, seconds, workers)
    defect_opts = defect_options(defects)
    camera = Camera(width=width, height=height, hfov_deg=float(hfov_deg), vfov_deg=float(vfov_deg))
    settings = {"seed": seed, "parts": parts, "flights": flights, "seconds": seconds, "images": images,
                "width": width, "height": height, "hfov_deg": hfov_deg, "vfov_deg": vfov_deg,
                "defects": options_dict(defect_opts)}
    _prepare_out(out, settings)
    tasks = plan_tasks(out, seed=seed, parts=parts, flights=flights, seconds=seconds, camera=camera, images=images,
                       defects=defect_opts)
    manifest_rows: list[dict] = []
    truth: list[dict] = []
    with tqdm(total=len(tasks), unit="flight", desc="aotdepth synth", disable=not progress) as bar:
        for part, results in groupby(_run(tasks, workers), key=lambda r: r.part):
            (out / part / "ImageSets").mkdir(parents=True, exist_ok=True)
            metadata = {**FILE_METADATA,
                        "description": f"Synthetic AOT (aotdepth, seed {seed}), camera {camera_of(part)}"
                                       + (f" ({CAMERA1_YAW_DEG:g} deg right of camera 0) " if camera_of(part) else " ")}
            planned_rows: list = []

            def flights_of(results=results, planned_rows=planned_rows):
                for r in results:
                    planned_rows.extend(r.encounter_rows)
                    manifest_rows.extend(r.files)
                    base = truth[-1]["defect"] if truth else 0   # defect numbers unique in the tree
                    truth.extend({**t, "defect": base + t["defect"]} for t in r.truth)
                    bar.update(1)
                    yield r.meta, r.entities_json

            gt_key = imagesets_key(part, GROUNDTRUTH_JSON)
            with open_atomic(out / gt_key, "w", newline="\n") as fh:
                write_groundtruth(fh, flights_of(), metadata)
            enc_key = imagesets_key(part, VALID_ENCOUNTERS_JSON)
            write_encounters(str(out / enc_key), derive_encounters(planned_rows))
            for key in (gt_key, enc_key):
                manifest_rows.append({"key": key, "size": (out / key).stat().st_size, "etag": None,
                                      "md5": md5_file(out / key), "path": key, "verified": True})
    write_manifest(out / MANIFEST_NAME, manifest_rows)
    if defect_opts is not None:
        write_truth(out / TRUTH_NAME, truth)
