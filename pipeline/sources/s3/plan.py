"""What the ``s3`` source fetches: the bucket's listings, turned into the objects of one part to bring over.

Per part the ImageSets files come first (they decide what else is wanted), then the images -- for the partial set
only those of the frames :class:`pipeline.aot.encounters.PartialSelection` keeps (the selection ingest uses, from
:mod:`pipeline.sources.selection`). Listings give each object's size and ETag, so nothing is asked per object, and
every listed key is checked against the AOT layout before a local path is built from it.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from botocore.exceptions import BotoCoreError, ClientError

from pipeline.aot.layout import (
    GROUNDTRUTH_JSON,
    VALID_ENCOUNTERS_JSON,
    parse_image_key,
    validate_flight_id,
    validate_part,
)
from pipeline.core.errors import AOTFormatError
from pipeline.sources.s3.client import DEFAULT_WORKERS, DownloadError, client_error
from pipeline.sources.selection import (
    OPTIONAL_IMAGESETS,
    REQUIRED_IMAGESETS,
    RemoteObject,
    partial_image_names,
    select_flights,
)
from pipeline.sources.verify import strip_etag


def list_prefix(client, bucket: str, prefix: str, *,
                delimiter: str | None = None) -> tuple[list[RemoteObject], list[str]]:
    """Every object (and common prefix, with a delimiter) under ``prefix``: paginated ``list_objects_v2``."""
    kwargs = {"Bucket": bucket, "Prefix": prefix}
    if delimiter:
        kwargs["Delimiter"] = delimiter
    objects, prefixes = [], []
    try:
        for page in client.get_paginator("list_objects_v2").paginate(**kwargs):
            objects += [RemoteObject(o["Key"], int(o["Size"]), strip_etag(o.get("ETag")))
                        for o in page.get("Contents", [])]
            prefixes += [p["Prefix"] for p in page.get("CommonPrefixes", [])]
    except ClientError as exc:
        raise client_error(exc, bucket, prefix) from None
    except BotoCoreError as exc:  # endpoint unreachable after every retry
        raise DownloadError(f"cannot list s3://{bucket}/{prefix}: {exc}") from None
    return objects, prefixes


def plan_imagesets(client, bucket: str, part: str) -> list[RemoteObject]:
    """The ImageSets files of one part: the ground truth and valid encounters (required), their CSVs if present."""
    validate_part(part)
    listed, _ = list_prefix(client, bucket, f"{part}/ImageSets/")
    by_key = {o.key: o for o in listed}
    if not listed:
        raise AOTFormatError(f"part {part!r} not found (no objects under {part}/ImageSets/)",
                             file=f"s3://{bucket}/{part}/")
    missing = [name for name in REQUIRED_IMAGESETS if f"{part}/{name}" not in by_key]
    if missing:
        raise AOTFormatError(f"part {part!r} lacks {', '.join(missing)}", file=f"s3://{bucket}/{part}/")
    return [by_key[f"{part}/{n}"] for n in REQUIRED_IMAGESETS + OPTIONAL_IMAGESETS if f"{part}/{n}" in by_key]


def plan_images(
    client,
    bucket: str,
    part: str,
    out: str | Path,
    *,
    partial: bool,
    flights: int | None,
    workers: int = DEFAULT_WORKERS,
) -> tuple[list[RemoteObject], list[str]]:
    """Images to fetch for one part (its ImageSets already under ``out``) and the wanted keys the bucket lacks.

    Partial: the kept frames of the partial-set flights. Full: every image of the listed flight folders. Either
    way one listing per flight folder (in parallel) gives size and ETag without a request per object. Every
    listed key is checked against the layout: one that is not an AOT image key is refused (``AOTFormatError``).
    """
    if partial:
        root = Path(out) / part
        wanted = partial_image_names(root / GROUNDTRUTH_JSON, root / VALID_ENCOUNTERS_JSON, flights=flights)
    else:
        wanted = dict.fromkeys(select_flights(list_flights(client, bucket, part), flights))

    def list_flight(flight_id: str) -> list[RemoteObject]:
        return list_prefix(client, bucket, f"{part}/Images/{flight_id}/")[0]

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        listings = {f: {o.key: o for o in listed} for f, listed in zip(wanted, pool.map(list_flight, wanted))}
    if partial:
        return _kept_images(part, wanted, listings)
    return _every_image(bucket, part, listings), []


def list_flights(client, bucket: str, part: str) -> list[str]:
    """The flight ids of one part's image folders, each checked against the layout."""
    _, folders = list_prefix(client, bucket, f"{part}/Images/", delimiter="/")
    ids = [p[len(f"{part}/Images/"):].rstrip("/") for p in folders]
    for flight_id in ids:
        validate_flight_id(flight_id, file=f"s3://{bucket}/{part}/Images/")
    return ids


def _kept_images(part: str, wanted: dict[str, list[str]],
                 listings: dict[str, dict[str, RemoteObject]]) -> tuple[list[RemoteObject], list[str]]:
    """The partial set: the listed objects of the wanted image names, and the wanted keys nobody listed."""
    objects, missing = [], []
    for flight_id, names in wanted.items():
        for name in names:
            key = f"{part}/Images/{flight_id}/{name}"
            parse_image_key(key)
            if key in listings[flight_id]:
                objects.append(listings[flight_id][key])
            else:
                missing.append(key)
    return objects, missing


def _every_image(bucket: str, part: str, listings: dict[str, dict[str, RemoteObject]]) -> list[RemoteObject]:
    """The full set: every listed object, refused all together if any key is not an image of its own folder."""
    objects, refused = [], []
    for flight_id, listed in listings.items():
        for key, obj in sorted(listed.items()):
            try:
                parsed = parse_image_key(key, file=f"s3://{bucket}")
            except AOTFormatError:
                refused.append(key)
                continue
            if (parsed.part, parsed.flight_id) != (part, flight_id):
                refused.append(key)
                continue
            objects.append(obj)
    if refused:
        shown = ", ".join(repr(k) for k in refused[:5])
        more = f" (and {len(refused) - 5} more)" if len(refused) > 5 else ""
        raise AOTFormatError(f"refused {len(refused)} key(s) outside the AOT layout: {shown}{more}",
                             file=f"s3://{bucket}/{part}/Images/")
    return objects
