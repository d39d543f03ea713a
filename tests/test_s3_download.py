"""The s3 source against a real local S3 endpoint (a moto server subprocess), with faults injected by a proxy."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from boto3.s3.transfer import TransferConfig

from pipeline import cli
from pipeline.core.errors import AOTFormatError
from pipeline.sources.s3.source import download
from pipeline.sources.journal import JOURNAL_NAME, Journal
from pipeline.sources.selection import RemoteObject, local_path, select_flights
from pipeline.sources.verify import etag_matches, multipart_etag
from pipeline.core.hashing import md5_file
from pipeline.sources.manifest import MANIFEST_NAME
from pipeline.sources.s3.client import make_client
from tests.faultproxy import FaultProxy
from tests.s3server import TEST_BUCKET, MotoServer, free_port, build_tiny_tree, make_public_bucket, tree_files, upload_tree

REPO = Path(__file__).resolve().parents[1]
PARTS = ["part1", "part2"]


@pytest.fixture(scope="module")
def server():
    with MotoServer() as srv:
        yield srv


@pytest.fixture(scope="module")
def source(server, tmp_path_factory):
    """The shared bucket (never modified by tests): a tiny tree of two parts; returns (files, partial keys)."""
    root = tmp_path_factory.mktemp("src")
    kept = build_tiny_tree(root, parts=PARTS)
    client = server.admin_client()
    make_public_bucket(client, TEST_BUCKET)
    return upload_tree(client, TEST_BUCKET, root), kept


def fresh_bucket(server, name: str, files: dict[str, bytes]) -> str:
    client = server.admin_client()
    make_public_bucket(client, name)
    for key, data in files.items():
        client.put_object(Bucket=name, Key=key, Body=data)
    return name


def run_cli(monkeypatch, *argv: str) -> int:
    # Only our command: the CLI imports every registered module, some of which other work may not have landed yet.
    monkeypatch.setattr(cli, "COMMANDS", {"download": "pipeline.sources.download_cli"})
    return cli.main(["download", *argv])


def assert_matches(out: Path, files: dict[str, bytes], keys: set[str]) -> None:
    got = tree_files(out)
    assert set(got) == keys
    assert all(got[k] == files[k] for k in keys)  # byte for byte
    assert not list(out.rglob("*.part"))
    rows = pq.read_table(out / MANIFEST_NAME).to_pylist()
    assert [r["key"] for r in rows] == sorted(keys)
    for r in rows:
        assert r["path"] == r["key"] and r["size"] == len(files[r["key"]]) and r["verified"]
        assert r["md5"] == r["etag"] == hashlib.md5(files[r["key"]]).hexdigest()


def test_partial_download_matches_source(server, source, tmp_path):
    files, kept = source
    result = download(tmp_path, bucket=TEST_BUCKET, parts=PARTS, partial=True, endpoint_url=server.url,
                      workers=4, progress=False)
    keys = kept["part1"] | kept["part2"]
    assert_matches(tmp_path, files, keys)
    assert result.counts["fetched"] == len(keys) and result.counts["missing"] == 0
    assert len(keys) < len(files) - 100  # the partial set really leaves frames (and a whole flight) out


def test_full_download_matches_source_and_is_deterministic(server, source, tmp_path):
    files, _ = source
    part1 = {k for k in files if k.startswith("part1/")}
    download(tmp_path / "a", bucket=TEST_BUCKET, parts=["part1"], partial=False, endpoint_url=server.url,
             workers=3, progress=False)
    download(tmp_path / "b", bucket=TEST_BUCKET, parts=["part1"], partial=False, endpoint_url=server.url,
             workers=1, progress=False)
    assert_matches(tmp_path / "a", files, part1)
    assert (tmp_path / "a" / MANIFEST_NAME).read_bytes() == (tmp_path / "b" / MANIFEST_NAME).read_bytes()


def test_flights_subset_is_the_first_sorted_flights(server, source, tmp_path):
    files, kept = source
    download(tmp_path / "p", bucket=TEST_BUCKET, parts=PARTS, partial=True, flights=1, endpoint_url=server.url,
             workers=2, progress=False)
    download(tmp_path / "f", bucket=TEST_BUCKET, parts=["part1"], partial=False, flights=2, endpoint_url=server.url,
             workers=2, progress=False)
    for part in PARTS:
        partial_flights = sorted({k.split("/")[2] for k in kept[part] if "/Images/" in k})
        got = {k.split("/")[2] for k in tree_files(tmp_path / "p") if k.startswith(f"{part}/Images/")}
        assert got == set(select_flights(partial_flights, 1))
    all_flights = sorted({k.split("/")[2] for k in files if k.startswith("part1/Images/")})
    got = {k.split("/")[2] for k in tree_files(tmp_path / "f") if "/Images/" in k}
    assert got == set(all_flights[:2])


def test_rerun_fetches_nothing(server, source, tmp_path):
    files, kept = source
    download(tmp_path, bucket=TEST_BUCKET, parts=["part1"], endpoint_url=server.url, workers=4, progress=False)
    with FaultProxy(server.url) as proxy:
        again = download(tmp_path, bucket=TEST_BUCKET, parts=["part1"], endpoint_url=proxy.url, workers=4,
                         progress=False)
        assert sum(proxy.object_gets().values()) == 0  # listings only
    assert again.counts["fetched"] == 0 and again.counts["skipped"] == len(kept["part1"])
    # Without the journal every file is hashed and still kept (MD5 == ETag): again no GET.
    (tmp_path / JOURNAL_NAME).unlink()
    with FaultProxy(server.url) as proxy:
        download(tmp_path, bucket=TEST_BUCKET, parts=["part1"], endpoint_url=proxy.url, workers=4, progress=False)
        assert sum(proxy.object_gets().values()) == 0
    assert_matches(tmp_path, files, kept["part1"])


def test_faults_are_survived_and_nothing_is_corrupt(server, source, tmp_path):
    files, kept = source
    with FaultProxy(server.url, seed=3, rate=0.35, max_faults_per_path=2) as proxy:
        result = download(tmp_path, bucket=TEST_BUCKET, parts=PARTS, endpoint_url=proxy.url, workers=4,
                          attempts=6, progress=False)
        kinds = {k for k, _, _ in proxy.faults}
    assert kinds == {"500", "503", "reset", "short"}
    assert len(proxy.faults) > 30
    keys = kept["part1"] | kept["part2"]
    assert_matches(tmp_path, files, keys)
    assert result.counts["verified"] == len(keys)


def test_faults_beyond_the_attempts_fail_clearly(server, source, tmp_path, monkeypatch):
    with FaultProxy(server.url, seed=1, rate=1.0, kinds=("short",), max_faults_per_path=100, objects_only=True) as proxy:
        code = run_cli(monkeypatch, "--out", str(tmp_path), "--bucket", TEST_BUCKET, "--parts", "part1",
                       "--endpoint-url", proxy.url, "--attempts", "2", "--workers", "2", "--no-progress")
    assert code == 1
    assert not [p for p in tmp_path.rglob("*") if p.is_file() and p.suffix in (".json", ".png", ".csv")]


@pytest.mark.slow
def test_killed_run_resumes_without_refetching(server, source, tmp_path):
    files, _ = source
    part1 = {k for k in files if k.startswith("part1/")}
    out = tmp_path / "out"
    runner = ("import sys; from pipeline import cli; cli.COMMANDS = {'download': 'pipeline.sources.download_cli'}; "
              "sys.exit(cli.main(sys.argv[1:]))")
    with FaultProxy(server.url, delay=0.03) as slow:  # slow enough to be killed mid-way
        proc = subprocess.Popen(
            [sys.executable, "-c", runner, "download", "--out", str(out), "--bucket", TEST_BUCKET, "--parts", "part1",
             "--full", "--endpoint-url", slow.url, "--workers", "2", "--no-progress"],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and len(list(out.glob("part1/Images/*/*.png"))) < 40:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    done = {k: v for k, v in tree_files(out).items()}
    assert 40 <= len(done) < len(part1)
    assert all(files[k] == v for k, v in done.items())  # a final name never holds a partial file
    with FaultProxy(server.url) as proxy:
        download(out, bucket=TEST_BUCKET, parts=["part1"], partial=False, endpoint_url=proxy.url, workers=4,
                 progress=False)
        gets = proxy.object_gets()
    assert not [k for k in done if gets[f"/{TEST_BUCKET}/{k}"]]  # nothing complete was fetched again
    assert sum(gets.values()) <= len(part1) - len(done)  # (a complete .part not yet renamed needs no GET)
    assert_matches(out, files, part1)


def test_changed_etag_is_fetched_again(server, source, tmp_path):
    files, kept = source
    subset = {k: files[k] for k in kept["part1"]}
    bucket = fresh_bucket(server, "aot-etag-change", subset)
    download(tmp_path, bucket=bucket, parts=["part1"], endpoint_url=server.url, workers=2, progress=False)
    images = sorted(k for k in subset if k.endswith(".png"))
    admin = server.admin_client()
    changed = {}
    for key in images[:2]:  # same size, new bytes: only the ETag tells
        changed[key] = bytes(b ^ 0xFF for b in subset[key][:8]) + subset[key][8:]
        admin.put_object(Bucket=bucket, Key=key, Body=changed[key])
    journal = Journal(tmp_path / JOURNAL_NAME)
    assert journal.get(images[0])["etag"] == hashlib.md5(subset[images[0]]).hexdigest()
    with FaultProxy(server.url) as proxy:
        result = download(tmp_path, bucket=bucket, parts=["part1"], endpoint_url=proxy.url, workers=2, progress=False)
        gets = proxy.object_gets()
    assert {k.split("/", 2)[2] for k in gets} == set(changed) and result.counts["fetched"] == 2
    assert_matches(tmp_path, {**subset, **changed}, set(subset))


def test_partial_temp_file_is_resumed_or_discarded(server, source, tmp_path):
    files, kept = source
    images = sorted(k for k in kept["part1"] if k.endswith(".png"))
    good, bad = images[0], images[1]
    for key, head in ((good, files[good][: len(files[good]) // 2]), (bad, b"\0" * (len(files[bad]) // 2))):
        path = local_path(tmp_path, key)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.with_name(path.name + ".part").write_bytes(head)
    download(tmp_path, bucket=TEST_BUCKET, parts=["part1"], endpoint_url=server.url, workers=2, progress=False)
    assert_matches(tmp_path, files, kept["part1"])


def test_multipart_etag_is_verified(server, source, tmp_path):
    files, kept = source
    bucket = fresh_bucket(server, "aot-multipart", {k: files[k] for k in kept["part1"] if "ImageSets" in k
                                                    and not k.endswith(".csv")})
    big = os.urandom(11 * 2**20 + 123)
    admin = server.admin_client()
    csv_key = "part1/ImageSets/groundtruth.csv"
    (tmp_path / "big.csv").write_bytes(big)
    admin.upload_file(str(tmp_path / "big.csv"), bucket, csv_key,
                      Config=TransferConfig(multipart_threshold=5 * 2**20, multipart_chunksize=5 * 2**20))
    etag = admin.head_object(Bucket=bucket, Key=csv_key)["ETag"].strip('"')
    assert etag.endswith("-3")
    result = download(tmp_path / "out", bucket=bucket, parts=["part1"], endpoint_url=server.url, workers=2,
                      progress=False)
    row = next(r for r in result.rows if r["key"] == csv_key)
    assert row["verified"] and row["etag"] == etag and row["md5"] == hashlib.md5(big).hexdigest()
    assert (tmp_path / "out" / csv_key).read_bytes() == big
    # A flipped byte no longer reproduces the multipart ETag (flipped, not replaced: random data starts with the
    # replacement byte once in 256 runs, which made this test fail by chance).
    (tmp_path / "bad.csv").write_bytes(bytes([big[0] ^ 0xFF]) + big[1:])
    obj = RemoteObject(csv_key, len(big), etag)
    assert multipart_etag(tmp_path / "big.csv", 5 * 2**20) == etag
    assert not etag_matches(tmp_path / "bad.csv", md5_file(tmp_path / "bad.csv"), obj)


@pytest.mark.parametrize("key", [
    "../etc/passwd", "/etc/passwd", "part1/Images/../../x.png", "part1/ImageSets/../../../x",
    "part1/ImageSets/other.json", "part1/Images/abc/def.png", "part1\\Images\\x.png", "part1/ImageSets/groundtruth.json\0",
    "part1/Images/" + "a" * 32 + "/" + "1" * 19 + "b" * 32 + ".png",  # folder and file name disagree
])
def test_local_path_refuses_keys_outside_the_layout(tmp_path, key):
    with pytest.raises(AOTFormatError):
        local_path(tmp_path, key)


def test_local_path_accepts_aot_keys(tmp_path):
    f = "0123456789abcdef" * 2
    assert local_path(tmp_path, f"part2/Images/{f}/{'1' * 19}{f}.png") == tmp_path.resolve() / "part2" / "Images" / f / f"{'1' * 19}{f}.png"
    assert local_path(tmp_path, "part1/ImageSets/groundtruth.json").name == "groundtruth.json"


def test_dotdot_key_in_the_bucket_is_refused(server, source, tmp_path, monkeypatch, capsys):
    files, kept = source
    flight = sorted(k for k in kept["part1"] if "/Images/" in k)[0].split("/")[2]
    evil = f"part1/Images/{flight}/../../../../evil.png"
    subset = {k: files[k] for k in kept["part1"]}
    bucket = fresh_bucket(server, "aot-evil", {**subset, evil: b"gotcha"})
    code = run_cli(monkeypatch, "--out", str(tmp_path / "out"), "--bucket", bucket, "--parts", "part1", "--full",
                   "--endpoint-url", server.url, "--no-progress")
    err = capsys.readouterr().err
    assert code == 2 and "refused 1 key" in err and "evil.png" in err
    assert not list(tmp_path.rglob("evil.png"))
    assert not list((tmp_path / "out").glob("part1/Images/*/*.png"))  # refused before any image is fetched


def test_missing_bucket_or_part_is_a_clear_error(server, source, tmp_path, monkeypatch, capsys):
    common = ["--out", str(tmp_path), "--endpoint-url", server.url, "--no-progress"]
    assert run_cli(monkeypatch, *common, "--bucket", "no-such-bucket", "--parts", "part1") == 2
    assert "bucket 'no-such-bucket' does not exist" in capsys.readouterr().err
    assert run_cli(monkeypatch, *common, "--bucket", TEST_BUCKET, "--parts", "part1,part7") == 2
    assert "part 'part7' not found" in capsys.readouterr().err
    assert run_cli(monkeypatch, *common, "--bucket", TEST_BUCKET, "--parts", "../x") == 2
    assert not (tmp_path / MANIFEST_NAME).exists()


def test_cli_download_and_endpoint_from_environment(server, source, tmp_path, monkeypatch):
    files, kept = source
    monkeypatch.setenv("AWS_ENDPOINT_URL", server.url)
    for var in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_PROFILE"):
        monkeypatch.delenv(var, raising=False)
    assert make_client().meta.endpoint_url == server.url
    assert run_cli(monkeypatch, "--out", str(tmp_path), "--bucket", TEST_BUCKET, "--parts", "part2",
                   "--workers", "3", "--no-progress") == 0
    assert_matches(tmp_path, files, kept["part2"])


def test_unreachable_endpoint_is_a_clear_error(tmp_path, monkeypatch, capsys):
    port = free_port()  # nothing listens there
    code = run_cli(monkeypatch, "--out", str(tmp_path), "--endpoint-url", f"http://127.0.0.1:{port}",
                   "--attempts", "2", "--no-progress")
    assert code == 1 and "cannot list" in capsys.readouterr().err


def test_anonymous_requests_carry_no_signature(server, source):
    client = make_client(endpoint_url=server.url)
    seen = []
    client.meta.events.register("before-send.s3.*", lambda request, **_: seen.append(dict(request.headers)))
    client.list_objects_v2(Bucket=TEST_BUCKET, Prefix="part1/ImageSets/")
    assert seen and all("Authorization" not in h for h in seen)


def test_journal_ignores_a_torn_last_line(tmp_path):
    path = tmp_path / JOURNAL_NAME
    path.write_text('{"key": "a", "md5": "1"}\n{"key": "a", "md5": "2"}\n{"key": "b", "md', encoding="utf-8")
    journal = Journal(path)
    assert journal.get("a")["md5"] == "2" and journal.get("b") is None
    journal.record({"key": "c", "md5": "3"})
    journal.compact()
    assert [line[:10] for line in path.read_text().splitlines()] == ['{"key": "a', '{"key": "c']


def test_stage_s3_branch(server, source, tmp_path):
    from stages.download import run

    files, kept = source
    opts = {"bucket": TEST_BUCKET, "parts": ["part1"], "partial": True, "flights": None, "workers": 2,
            "attempts": 3, "endpoint_url": server.url, "profile": None}
    run({"source": "s3", "out": str(tmp_path), "s3": opts})
    assert_matches(tmp_path, files, kept["part1"])


@pytest.mark.slow
def test_synthetic_tree_partial_download_is_what_ingest_selects(server, tmp_path):
    """Another implementation path as the referee: ingest's partial frames are exactly the downloaded images."""
    generate = pytest.importorskip("pipeline.sources.synthetic").generate
    ingest = pytest.importorskip("pipeline.curation.ingest").ingest
    generate(tmp_path / "src", seed=3, parts=PARTS, flights=4, seconds=6, width=64, height=48, workers=1,
             progress=False)
    files = upload_tree(server.admin_client(), fresh_bucket(server, "aot-synthetic", {}), tmp_path / "src")
    download(tmp_path / "raw", bucket="aot-synthetic", parts=PARTS, partial=True, endpoint_url=server.url,
             workers=4, progress=False)
    ingest(tmp_path / "raw", tmp_path / "interim", partial=True)
    frames = pq.read_table(tmp_path / "interim" / "frames.parquet").to_pylist()
    selected = {f"{r['part']}/Images/{r['flight_id']}/{r['img_name']}" for r in frames}
    got = tree_files(tmp_path / "raw")
    assert selected and {k for k in got if "/Images/" in k} == selected
    assert all(files[k] == v for k, v in got.items())


def test_credentials_are_used_only_when_given(monkeypatch):
    from botocore import UNSIGNED

    for var in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_PROFILE"):
        monkeypatch.delenv(var, raising=False)
    assert make_client(endpoint_url="http://127.0.0.1:9").meta.config.signature_version is UNSIGNED
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", "AKIDEXAMPLE")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "secret")
    assert make_client(endpoint_url="http://127.0.0.1:9").meta.config.signature_version is not UNSIGNED
    assert make_client(endpoint_url="http://127.0.0.1:9", sign=False).meta.config.signature_version is UNSIGNED
    retries = make_client(endpoint_url="http://127.0.0.1:9", attempts=7).meta.config.retries
    assert retries == {"mode": "standard", "total_max_attempts": 7}  # 7 tries in all, not 1 + 7
