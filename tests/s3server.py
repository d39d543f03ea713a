"""A real local S3 endpoint for tests and benchmarks: a moto server subprocess, and a tiny AOT tree to put in it.

moto serves unsigned (anonymous) requests for an object only when the bucket policy or the object ACL allows it,
as S3 does; :func:`make_public_bucket` sets the policy the public AOT bucket has (GetObject and ListBucket for *).
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import boto3
import cv2
import numpy as np

from pipeline.aot.encounters import derive_encounters, rows_from_entities, write_encounters
from pipeline.aot.groundtruth import FlightMeta, entity, write_groundtruth
from pipeline.aot.layout import (
    GROUNDTRUTH_CSV,
    GROUNDTRUTH_JSON,
    VALID_ENCOUNTERS_JSON,
    image_key,
    image_name,
)

TEST_BUCKET = "aot-test-bucket"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class MotoServer:
    """``python -m moto.server`` on 127.0.0.1 and a free port; use as a context manager."""

    def __init__(self, startup_timeout: float = 30.0):
        self.startup_timeout = startup_timeout
        self.proc: subprocess.Popen | None = None
        self.port = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> MotoServer:
        for _ in range(3):  # a free port can be taken between the probe and the bind: try again
            self.port = free_port()
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(self.port)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
            deadline = time.monotonic() + self.startup_timeout
            while time.monotonic() < deadline and self.proc.poll() is None:
                try:
                    urllib.request.urlopen(self.url + "/moto-api/", timeout=1).close()
                    return self
                except OSError:
                    time.sleep(0.1)
            self.stop()
        raise RuntimeError("moto server did not start")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None

    def admin_client(self):
        """A signed client (moto accepts any credentials) for creating buckets and uploading."""
        return boto3.client(
            "s3", endpoint_url=self.url, region_name="us-east-1",
            aws_access_key_id="testing", aws_secret_access_key="testing",
        )

    def reset(self) -> None:
        """Forgets every bucket (moto's reset API), so tests sharing one server start clean."""
        req = urllib.request.Request(self.url + "/moto-api/reset", method="POST")
        urllib.request.urlopen(req, timeout=10).close()

    def __enter__(self) -> MotoServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def make_public_bucket(client, bucket: str = TEST_BUCKET) -> str:
    client.create_bucket(Bucket=bucket)
    # moto names a HEAD "s3:HeadObject" (S3 itself grants it with GetObject), so it is listed too.
    policy = {"Version": "2012-10-17", "Statement": [{
        "Effect": "Allow", "Principal": "*", "Action": ["s3:GetObject", "s3:HeadObject", "s3:ListBucket"],
        "Resource": [f"arn:aws:s3:::{bucket}", f"arn:aws:s3:::{bucket}/*"],
    }]}
    client.put_bucket_policy(Bucket=bucket, Policy=json.dumps(policy))
    return bucket


def upload_tree(client, bucket: str, root: str | Path) -> dict[str, bytes]:
    """Puts every file of the AOT tree under ``root`` at its relative path; returns key -> bytes.

    Hidden files and a generator's ``manifest.parquet`` at the top are not part of the bucket's layout: skipped.
    """
    root = Path(root)
    uploaded = {}
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        if path.name.startswith(".") or path.relative_to(root).as_posix() == "manifest.parquet":
            continue
        uploaded[path.relative_to(root).as_posix()] = path.read_bytes()
    with ThreadPoolExecutor(8) as pool:
        list(pool.map(lambda kv: client.put_object(Bucket=bucket, Key=kv[0], Body=kv[1]), uploaded.items()))
    return uploaded


def _flight_id(seed: int, part: str, i: int) -> str:
    return hashlib.md5(f"{seed}/{part}/{i}".encode()).hexdigest()


def _png(rng: np.random.Generator, width: int, height: int) -> bytes:
    ok, buf = cv2.imencode(".png", rng.integers(0, 256, (height, width), dtype=np.uint8))
    assert ok
    return buf.tobytes()


def build_tiny_tree(
    root: str | Path, *, seed: int = 0, parts=("part1",), frames: int = 60, width: int = 24, height: int = 16,
    csv: bool = True,
) -> dict[str, set[str]]:
    """A small AOT tree laid out like the bucket. Per part three flights:

    - flight 0: Helicopter1 within 700 m in frames 0..39, at 900 m after -> encounter 0..39;
    - flight 1: Airplane1 at 300 m in frames 15..50 and an unplanned Bird1 throughout -> encounter 15..50;
    - flight 2: a Bird1 in frames 0..29 only, empty frames after -> no encounter (not in the partial set).
    Returns part -> the keys of the partial set (ImageSets files and the images of the kept frames).
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    kept: dict[str, set[str]] = {}
    for part in parts:
        flights = []
        frame_keys: dict[tuple[str, int], str] = {}
        for i in range(3):
            flight_id = _flight_id(seed, part, i)
            t0 = 1_600_000_000_000_000_000 + (i + 1) * 10**12
            ents = []
            for frame in range(frames):
                t = t0 + frame * 100_000_000
                name = image_name(t, flight_id)
                common = {"time_ns": t, "frame": frame, "flight_id": flight_id, "img_name": name}
                objs = []
                if i == 0:
                    objs.append(dict(object_id="Helicopter1", range_m=200.0 + 5 * frame if frame < 40 else 900.0))
                if i == 1:
                    objs.append(dict(object_id="Bird1", range_m=None))
                    if 15 <= frame <= 50:
                        objs.append(dict(object_id="Airplane1", range_m=300.0))
                if i == 2 and frame < 30:
                    objs.append(dict(object_id="Bird1", range_m=None))
                for o in objs:
                    ents.append(entity(**common, **o, bb=(4.0, 3.0, 6.0, 6.0), is_above_horizon=1))
                if not objs:
                    ents.append(entity(**common))
                frame_keys[(flight_id, frame)] = image_key(part, flight_id, t)
                path = root / frame_keys[(flight_id, frame)]
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(_png(rng, width, height))
            flights.append((FlightMeta(flight_id, frames, width, height), ents))
        sets = root / part / "ImageSets"
        sets.mkdir(parents=True, exist_ok=True)
        with open(root / part / GROUNDTRUTH_JSON, "w", encoding="utf-8") as fh:
            write_groundtruth(fh, flights)
        encounters = derive_encounters(rows_from_entities(e for _, es in flights for e in es))
        write_encounters(str(root / part / VALID_ENCOUNTERS_JSON), encounters)
        kept[part] = {f"{part}/{GROUNDTRUTH_JSON}", f"{part}/{VALID_ENCOUNTERS_JSON}"}
        for rec in encounters:
            kept[part].update(frame_keys[(rec["flight_id"], f)] for f in range(rec["framemin"], rec["framemax"] + 1))
        if csv:
            lines = ["time,id,flight_id,img_name,frame"]
            lines += [f"{e['time']},{e.get('id', '')},{e['flight_id']},{e['img_name']},{e['blob']['frame']}"
                      for _, es in flights for e in es]
            (root / part / GROUNDTRUTH_CSV).write_text("\n".join(lines) + "\n", encoding="utf-8")
            kept[part].add(f"{part}/{GROUNDTRUTH_CSV}")
    return kept


def tree_files(root: str | Path) -> dict[str, bytes]:
    """key -> bytes of every regular file under ``root`` (following part links), hidden and temporary files excluded."""
    root = Path(root)
    out = {}
    for dirpath, _, files in os.walk(root, followlinks=True):
        for f in files:
            path = Path(dirpath) / f
            key = path.relative_to(root).as_posix()
            if not f.startswith(".") and not f.endswith(".part") and f != "manifest.parquet":
                out[key] = path.read_bytes()
    return out
