"""``results/datasheet.md``: what is in the sharded splits, what the label rules changed, how balanced the
splits are, and where everything came from.

Split balance is the Jensen-Shannon divergence (base 2, so 0 = identical, 1 = disjoint) between two splits'
relative histograms: of the classes (``CLASSES`` order) and of the 100 m distance bins over [0, 700 m) -- the
very distributions of the paper's figures 1 and 2 (``pipeline.reporting.figures``). An empty histogram has no
distribution; its divergences are shown as ``n/a``. For the synthetic source it also says how the data departs
from AOT (frame and field of view, flight count and length), since results on it are read against the paper's.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import polars as pl
import yaml

from pipeline.core.atomic import write_text_atomic
from pipeline import depthbins
from pipeline.aot.classes import CLASSES
from pipeline.aot.facts import AOT_FLIGHTS, AOT_HEIGHT_PX, AOT_HFOV_DEG, AOT_SEQUENCE_S, AOT_VFOV_DEG, AOT_WIDTH_PX
from pipeline.core import markdown
from pipeline.curation.divergence import js_divergence
from pipeline.sources.synthetic.defects import KINDS, defect_options
from pipeline.sources.synthetic.scene import DROPOUT_FRAMES, DROPOUT_GAPS, SIZE_M
from pipeline.core.errors import AOTFormatError
from pipeline.core.hashing import sha256_file
from pipeline.reporting.figures import SPLITS, class_counts, depth_counts

# Sections of params.yaml that shape the curated data (others, e.g. training, do not).
PROVENANCE_SECTIONS = ("download", "ingest", "fix_labels", "subsample", "split", "shard")
MAX_QUARANTINE_LISTED = 20


def split_balance(objects_by_split: Mapping[str, pl.DataFrame]) -> dict[str, dict[str, float | None]]:
    """``{"class": {"train-val": jsd, ...}, "depth": {...}}`` over every pair of splits."""
    hists = {"class": {s: class_counts(objects_by_split[s]) for s in SPLITS},
             "depth": {s: depth_counts(objects_by_split[s]) for s in SPLITS}}
    return {name: {f"{a}-{b}": js_divergence(h[a], h[b]) for a, b in itertools.combinations(SPLITS, 2)}
            for name, h in hists.items()}


PLACEHOLDER_BIN_M = 100.0
PLACEHOLDER_LAST_BIN_M = 1500.0   # one row for everything at or beyond this range


def placeholder_share(objects: pl.DataFrame) -> list[list[Any]]:
    """Per 100 m bin of the (raw) labelled range: objects, placeholder boxes among them, their share."""
    if "placeholder_box" not in objects.columns or not objects.height:
        return []
    ranged = objects.filter(pl.col("range_m_raw").is_not_null()).with_columns(
        (pl.col("range_m_raw").clip(upper_bound=PLACEHOLDER_LAST_BIN_M) // PLACEHOLDER_BIN_M).cast(pl.Int64)
        .alias("bin"))
    rows = []
    for b, n, k in (ranged.group_by("bin").agg(pl.len(), pl.col("placeholder_box").sum()).sort("bin").iter_rows()):
        lo = int(b * PLACEHOLDER_BIN_M)
        label = f">= {lo} m" if lo >= PLACEHOLDER_LAST_BIN_M else f"{lo}-{lo + int(PLACEHOLDER_BIN_M)} m"
        rows.append([label, n, k, f"{k / n:.3f}"])
    return rows


def cross_part_flights(splits: pl.DataFrame) -> dict[str, int]:
    """Flight IDs recorded by more than one part (camera) per split; refuses a flight ID split across splits."""
    per_id = splits.group_by("flight_id").agg(pl.col("part").n_unique().alias("parts"),
                                              pl.col("split").unique().sort().alias("splits"))
    broken = per_id.filter(pl.col("splits").list.len() > 1).sort("flight_id")
    if broken.height:
        fid, where = broken["flight_id"][0], ", ".join(broken["splits"][0].to_list())
        raise AOTFormatError(f"flight {fid} is in several splits ({where}): one flight id must get one split",
                             file="splits.csv", record=f"flight_id {fid}")
    cross = per_id.filter(pl.col("parts") > 1).with_columns(pl.col("splits").list.first().alias("split"))
    return {s: int((cross["split"] == s).sum()) for s in SPLITS}


def cross_part_section(splits: pl.DataFrame) -> list[str]:
    counts = cross_part_flights(splits)
    return ["## Flights recorded by several cameras", "",
            "Flight ids present in more than one part (AOT's part3 is camera 1 and re-records flights of part1 and "
            "part2). The split is by flight id, so every part of such a flight is in the same split (checked).", "",
            *_table(["split", "cross-part flights"], [[s, counts[s]] for s in SPLITS]), ""]


AIRCRAFT_M = SIZE_M["Airplane"][0]   # the generator's nominal airplane (and helicopter) size
SYNTHETIC_KEYS = ("width", "height", "hfov_deg", "vfov_deg", "flights", "seconds")


def synthetic_departures(params: Mapping[str, Any], flights_by_split: Mapping[str, int]) -> list[str]:
    """How (and why) a synthetic tree departs from AOT: frame and field of view, flight count and length; [] for
    real data. Every number comes from ``params`` (download.synthetic, train.input_size) and the split counts."""
    download = params.get("download", {})
    if download.get("source") != "synthetic":
        return []
    synth = download.get("synthetic") or {}
    lines = ["## How the synthetic data departs from AOT", ""]
    missing = [k for k in SYNTHETIC_KEYS if k not in synth]
    if missing:
        return lines + [f"download.synthetic lacks {', '.join(missing)}: not described.", ""]
    w, h, hfov, vfov = synth["width"], synth["height"], float(synth["hfov_deg"]), float(synth["vfov_deg"])
    pitch = 1000 * math.radians(hfov) / w
    focal = (w / 2) / math.tan(math.radians(hfov) / 2)
    lines += [f"- **Frame**: {w} x {h} px over {hfov:g} x {vfov:g} degrees ({pitch:.3f} mrad/px), a "
              f"{100 * w / AOT_WIDTH_PX:.1f} % x {100 * h / AOT_HEIGHT_PX:.1f} % crop of AOT's {AOT_WIDTH_PX} x "
              f"{AOT_HEIGHT_PX} px over {AOT_HFOV_DEG:g} x {AOT_VFOV_DEG:g} degrees "
              f"({1000 * math.radians(AOT_HFOV_DEG) / AOT_WIDTH_PX:.3f} mrad/px). Why: at AOT's pixel pitch objects "
              "keep AOT's pixel sizes; a frame no larger than the network's input is not downscaled."]
    size = params.get("train", {}).get("input_size")
    if isinstance(size, (int, float)) and size > 0:
        ratio = min(size / w, size / h)
        lines += [f"  The {int(size)} px training input letterboxes it with ratio {ratio:.3f}"
                  + (" (native scale: a 6 px bird stays 6 px)." if ratio >= 1 else
                     f" (downscaled: a 6 px bird becomes {6 * ratio:.1f} px).")]
    lines += [f"  The price of the narrow view: an {AIRCRAFT_M:g} m aircraft is wider than half the frame nearer "
              f"than {2 * focal * AIRCRAFT_M / w:.0f} m and than the whole frame nearer than {focal * AIRCRAFT_M / w:.0f} "
              "m; such boxes are clipped at the border (AOT's full frame would hold them).",
              f"- **Flights**: {synth['flights']} flights of {float(synth['seconds']):g} s (AOT: about "
              f"{AOT_SEQUENCE_S} s each, {' / '.join(f'{n:,}' for n in AOT_FLIGHTS.values())} flights in "
              f"{' / '.join(AOT_FLIGHTS)}), {sum(flights_by_split.values())} flight ids in the splits "
              f"({', '.join(f'{s} {flights_by_split[s]}' for s in SPLITS)}). Why: the evaluation resamples test "
              "flights (the flight bootstrap), so val and test need many flight ids; short flights give more of them "
              "for the same number of frames, each still long enough for one encounter.",
              "- **Kept from AOT**: at most one planned object per flight (mostly helicopters, a few drones, all of "
              "them planned), part3 as camera 1 re-recording every 2nd of its flights under the camera-0 flight id "
              "(AOT: 716 of 1,531), irregular frame times, gaps, placeholder boxes (below), bare NaN ranges and the "
              "misspelt BIrd.",
              "- **More often than in AOT**: glitch runs of bogus planned ranges (AOT: 7 runs in 4,154 flights; here "
              "every part's first flight and about 1 in 10 planned objects), so that the glitch rule is exercised.",
              f"- **Empty frames (an assumption: AOT publishes no rate)**: each planned object's label drops out for "
              f"{DROPOUT_FRAMES[0]}-{DROPOUT_FRAMES[1]} frames, {DROPOUT_GAPS[0]}-{DROPOUT_GAPS[1] - 1} tries per "
              "object, where the object is not drawn either; inside an encounter such a frame with nothing else "
              "labelled is AOT's empty frame (an entity without an object), and every stage carries it.",
              ""]
    return lines + planted_defects(synth)


def planted_defects(synth: Mapping[str, Any]) -> list[str]:
    """The planted label defects of download.synthetic.defects (pipeline/sources/synthetic/defects.py), stated
    as the assumptions they are: every kind, its rate and what the rate is per; [] when none are planted."""
    opts = defect_options(synth.get("defects"))
    if opts is None:
        return []
    rows = [[kind, f"{rate:g}", k.unit, k.description] for kind, k in KINDS.items()
            for rate in [opts.rates()[kind]]]
    return ["## Planted label defects (assumptions, not AOT's)", "",
            "This tree carries label defects planted on purpose (download.synthetic.defects, seed "
            f"{opts.seed}), with their truth in planted_defects.csv beside the raw tree: the suspects queue is "
            "measured on them (bench/bench_suspects.py). AOT's own rates of these kinds are unmeasured (overlooked "
            "objects, class confusions, loose boxes and id switches have no public count); the kinds below are what "
            "annotators are known to get wrong, the rates are chosen so that each kind occurs a few dozen times, "
            "and a frame-level rate applies at 10 Hz (about a fifth of those defects survive subsample).", "",
            *markdown.table(["kind", "rate", "per", "what is planted"], rows), ""]


def _table(header: list[str], rows: list[list[Any]]) -> list[str]:
    """A Markdown table; columns holding only numbers are right-aligned."""
    numeric = [bool(rows) and all(isinstance(r[i], (int, float)) or r[i] == "n/a" or _is_number(r[i])
                                  for r in rows) for i in range(len(header))]
    return markdown.table(header, rows, "".join("r" if n else "l" for n in numeric))


def _is_number(text: Any) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4f}"


def render_datasheet(
    *,
    objects_by_split: Mapping[str, pl.DataFrame],
    frames_by_split: Mapping[str, int],
    flights_by_split: Mapping[str, int],
    manifests: Mapping[str, dict[str, Any]],
    label_fixes: pl.DataFrame,
    splits: pl.DataFrame,
    params: Mapping[str, Any],
    hashes: Mapping[str, str],
    curated_objects: pl.DataFrame | None = None,
) -> str:
    """The datasheet as Markdown; every number is computed from the arguments."""
    lines = ["# Datasheet: curated AOT splits for object-level depth", "",
             "Generated by the `histograms` stage (`pipeline/reporting/datasheet.py`) from the shard manifests and the "
             "curated tables. Counts are of what the shards hold: quarantined frames are counted apart.", ""]

    lines += ["## Splits", ""]
    rows = []
    for s in SPLITS:
        o = objects_by_split[s]
        with_range = o.filter(pl.col("range_m").is_not_null()) if o.height else o
        beyond = int((with_range["range_m"] >= depthbins.D_MAX_M).sum()) if with_range.height else 0
        rows.append([s, flights_by_split[s], frames_by_split[s], manifests[s]["quarantined_count"], o.height,
                     with_range.height, beyond, len(manifests[s]["shards"])])
    lines += _table(["split", "flights", "frames", "quarantined frames", "objects", "objects with range",
                     "of which >= 700 m", "shards"], rows) + [""]

    lines += synthetic_departures(params, flights_by_split)
    lines += cross_part_section(splits)

    lines += ["## Objects per class", ""]
    counts = {s: class_counts(objects_by_split[s]) for s in SPLITS}
    lines += _table(["class", *SPLITS], [[c, *(int(counts[s][i]) for s in SPLITS)] for i, c in enumerate(CLASSES)])
    lines += [""]

    lines += ["## Objects with range per distance bin", ""]
    depth = {s: depth_counts(objects_by_split[s]) for s in SPLITS}
    lines += _table(["distance", *SPLITS], [[depthbins.LABELS[i], *(int(depth[s][i]) for s in SPLITS)]
                                            for i in range(depthbins.NUM_BINS)]) + [""]

    lines += ["## Label fixes and flags", "",
              "One row per rule and action (`fixed`: the value was changed; `flagged`: kept and reported), "
              "counted per split of the object's flight.", ""]
    if label_fixes.height:
        fixes = label_fixes.join(splits, on=["part", "flight_id"], how="left").with_columns(
            pl.col("split").fill_null("unsplit"))
        grouped = fixes.group_by("rule", "action", "split").len().sort("rule", "action", "split")
        per: dict[tuple[str, str], dict[str, int]] = {}
        for rule, action, split, n in grouped.iter_rows():
            per.setdefault((rule, action), {})[split] = n
        lines += _table(["rule", "action", *SPLITS, "total"],
                        [[r, a, *(d.get(s, 0) for s in SPLITS), sum(d.values())] for (r, a), d in sorted(per.items())])
    else:
        lines += ["No label was fixed or flagged."]
    lines += [""]

    lines += ["## Placeholder boxes per distance bin", "",
              "Curated objects whose box has exactly one of AOT's fixed placeholder sizes (`placeholder_box`; "
              "`fix_labels.placeholder_sizes_px`), per 100 m bin of the labelled (raw) range, all splits.", ""]
    share = placeholder_share(curated_objects if curated_objects is not None else pl.DataFrame())
    lines += (_table(["distance", "objects", "placeholder boxes", "share"], share) if share
              else ["No curated object with a range (or no placeholder_box column)."]) + [""]

    lines += ["## Split balance", "",
              "Jensen-Shannon divergence (bits; 0 = same distribution, 1 = disjoint) between the splits' class "
              "histograms and their 100 m distance-bin histograms over [0, 700 m).", ""]
    balance = split_balance(objects_by_split)
    pairs = list(balance["class"])
    lines += _table(["histogram", *pairs], [[name, *(_fmt(balance[name][p]) for p in pairs)]
                                            for name in ("class", "depth")]) + [""]

    quarantined = [(s, q) for s in SPLITS for q in manifests[s]["quarantined"]]
    lines += ["## Quarantined frames", ""]
    if quarantined:
        lines += [f"{len(quarantined)} frame(s) could not be sharded (first {MAX_QUARANTINE_LISTED} listed; all "
                  "are in the manifests).", ""]
        lines += _table(["split", "key", "reason", "detail"],
                        [[s, q["key"], q["reason"], q["detail"]] for s, q in quarantined[:MAX_QUARANTINE_LISTED]])
    else:
        lines += ["None: every curated frame was sharded."]
    lines += [""]

    download = params.get("download", {})
    parts = sorted(set(splits["part"].to_list())) if splits.height else []
    lines += ["## Provenance", "",
              f"- source: `{download.get('source', 'unknown')}`",
              f"- parts: {', '.join(f'`{p}`' for p in parts) or 'none'}", "",
              "Manifests (sha256):", ""]
    lines += _table(["file", "sha256"], [[f"`{k}`", f"`{v}`"] for k, v in sorted(hashes.items())]) + [""]
    shown = {k: params[k] for k in PROVENANCE_SECTIONS if k in params}
    lines += ["Parameters (params.yaml sections that shape the data):", "", "```yaml",
              yaml.safe_dump(shown, sort_keys=True, default_flow_style=False).rstrip(), "```", ""]
    return "\n".join(lines)


def load_split_objects(shard_root: str | Path) -> dict[str, pl.DataFrame]:
    """The objects of every split, as the shards hold them (the figures and the datasheet read the same)."""
    from pipeline.shards.reader import read_split_objects

    return {s: read_split_objects(Path(shard_root) / s) for s in SPLITS}


def write_datasheet(
    path: str | Path,
    *,
    shard_root: str | Path,
    curated_dir: str | Path,
    raw_manifest: str | Path,
    params: Mapping[str, Any],
    objects_by_split: Mapping[str, pl.DataFrame] | None = None,
) -> str:
    """Reads the manifests and curated tables, writes the datasheet and returns its text."""
    from pipeline.shards.manifest import MANIFEST_NAME, read_manifest

    shard_root, curated_dir, raw_manifest = Path(shard_root), Path(curated_dir), Path(raw_manifest)
    manifests = {s: read_manifest(shard_root / s) for s in SPLITS}
    objects_by_split = objects_by_split or load_split_objects(shard_root)
    splits = pl.read_csv(curated_dir / "splits.csv", schema_overrides={"part": pl.String, "flight_id": pl.String,
                                                                       "split": pl.String})
    fixes_path = curated_dir / "label_fixes.parquet"
    label_fixes = pl.read_parquet(fixes_path) if fixes_path.exists() else pl.DataFrame(
        schema={"part": pl.String, "flight_id": pl.String, "rule": pl.String, "action": pl.String})
    if not raw_manifest.is_file():
        raise AOTFormatError("missing: the download stage writes it (the datasheet records its sha256)",
                             file=str(raw_manifest))
    # Keys relative to the data folder, so the text never holds an absolute path.
    hashes = {f"{raw_manifest.parent.name}/{raw_manifest.name}": sha256_file(raw_manifest)}
    for s in SPLITS:
        hashes[f"{shard_root.name}/{s}/{MANIFEST_NAME}"] = sha256_file(shard_root / s / MANIFEST_NAME)
    objects_path = curated_dir / "objects.parquet"
    curated_objects = (pl.read_parquet(objects_path, columns=["range_m_raw", "placeholder_box"])
                       if objects_path.exists() and "placeholder_box" in pl.read_parquet_schema(objects_path) else None)
    text = render_datasheet(
        curated_objects=curated_objects,
        objects_by_split=objects_by_split,
        frames_by_split={s: manifests[s]["samples"] for s in SPLITS},
        flights_by_split={s: splits.filter(pl.col("split") == s)["flight_id"].n_unique() for s in SPLITS},
        manifests=manifests, label_fixes=label_fixes, splits=splits, params=params, hashes=hashes,
    )
    write_text_atomic(path, text)
    return text
