"""The local source: an existing AOT copy verified in place (no copy), the same selection and manifest as s3."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pipeline import cli
from pipeline.core.errors import AOTFormatError
from pipeline.sources.journal import JOURNAL_NAME
from pipeline.sources.local import complete, use_local
from pipeline.sources.manifest import MANIFEST_NAME, SCHEMA
from tests.s3server import build_tiny_tree, tree_files


@pytest.fixture()
def copy(tmp_path):
    root = tmp_path / "copy"
    kept = build_tiny_tree(root, parts=("part1", "part2"))
    return root, kept


def manifest(out: Path) -> list[dict]:
    table = pq.read_table(out / MANIFEST_NAME)
    assert table.schema.equals(SCHEMA)
    return table.to_pylist()


def regular_files(folder: Path) -> list[Path]:
    """Files under ``folder`` without following links (what a copy would have created)."""
    return [Path(d) / f for d, _, fs in os.walk(folder) for f in fs]


def test_in_place_partial_manifest(copy):
    root, kept = copy
    before = {p: p.stat().st_mtime_ns for p in regular_files(root)}
    result = use_local(root, root, parts=["part1", "part2"], partial=True, workers=2, progress=False)
    rows = manifest(root)
    keys = kept["part1"] | kept["part2"]
    assert [r["key"] for r in rows] == sorted(keys) and result.counts["files"] == len(keys)
    for r in rows:
        data = (root / r["path"]).read_bytes()
        assert r["size"] == len(data) and r["md5"] == hashlib.md5(data).hexdigest() and r["verified"]
        assert r["etag"] is None  # unknown without the bucket
    after = {p: p.stat().st_mtime_ns for p in regular_files(root) if p.name != MANIFEST_NAME}
    assert after == before  # nothing touched, nothing copied
    assert not [p for p in root.iterdir() if p.is_symlink()]


def test_copy_elsewhere_is_linked_not_copied(copy, tmp_path):
    root, kept = copy
    out = tmp_path / "raw"
    use_local(root, out, parts=["part1"], partial=False, workers=2, progress=False)
    assert (out / "part1").is_symlink() and os.path.samefile(out / "part1", root / "part1")
    assert [p.name for p in regular_files(out)] == [MANIFEST_NAME]  # only the manifest is new
    rows = manifest(out)
    source = tree_files(root)
    assert [r["key"] for r in rows] == sorted(k for k in source if k.startswith("part1/"))
    assert all((out / r["path"]).read_bytes() == source[r["key"]] for r in rows)
    use_local(root, out, parts=["part1"], partial=False, workers=2, progress=False)  # a re-run keeps the link


def test_flights_subset_matches_s3_selection(copy, tmp_path):
    root, kept = copy
    use_local(root, tmp_path / "p", parts=["part1"], partial=True, flights=1, workers=1, progress=False)
    flights = sorted({k.split("/")[2] for k in kept["part1"] if "/Images/" in k})
    keys = [r["key"] for r in manifest(tmp_path / "p")]
    assert {k.split("/")[2] for k in keys if "/Images/" in k} == {flights[0]}
    assert set(keys) == {k for k in kept["part1"] if "/Images/" not in k or flights[0] in k}


def test_truncated_files_are_refused(copy):
    root, kept = copy
    image = sorted(k for k in kept["part1"] if k.endswith(".png"))[3]
    data = (root / image).read_bytes()
    (root / image).write_bytes(data[: len(data) - 5])
    with pytest.raises(AOTFormatError, match="1 incomplete file"):
        use_local(root, root, parts=["part1"], progress=False)
    assert not (root / MANIFEST_NAME).exists()


def test_completeness_check(tmp_path):
    png = tmp_path / "a.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + b"x" * 20 + b"\x00\x00\x00\x00IEND\xaeB`\x82")
    assert complete(png)
    png.write_bytes(b"GIF89a" + b"x" * 40)
    assert not complete(png)
    js = tmp_path / "g.json"
    js.write_text('{"samples": {}}\n')
    assert complete(js)
    js.write_text('{"samples": {"a": [1, 2')
    assert not complete(js)


def test_stray_files_refused_and_temporaries_ignored(copy):
    root, _ = copy
    folder = next((root / "part1" / "Images").iterdir())
    (folder / (next(folder.iterdir()).name + ".part")).write_bytes(b"half")
    result = use_local(root, root, parts=["part1"], partial=False, progress=False)
    assert not [r for r in result.rows if r["key"].endswith(".part")]
    (folder / "notes.txt").write_text("hello")
    with pytest.raises(AOTFormatError, match="refused 1 file"):
        use_local(root, root, parts=["part1"], partial=False, progress=False)


def test_missing_part_and_conflicting_out(copy, tmp_path):
    root, _ = copy
    with pytest.raises(AOTFormatError, match="part 'part3' not found"):
        use_local(root, tmp_path / "o", parts=["part3"], progress=False)
    (tmp_path / "o" / "part1").mkdir(parents=True)
    with pytest.raises(AOTFormatError, match="exists and is not"):
        use_local(root, tmp_path / "o", parts=["part1"], progress=False)


def test_journal_of_an_s3_copy_supplies_etags(copy):
    root, kept = copy
    use_local(root, root, parts=["part1"], progress=False)
    key = sorted(kept["part1"])[0]
    st = (root / key).stat()
    (root / JOURNAL_NAME).write_text(
        f'{{"key": "{key}", "size": {st.st_size}, "mtime_ns": {st.st_mtime_ns}, "etag": "e" , "md5": "m", '
        f'"verified": true}}\n', encoding="utf-8")
    rows = {r["key"]: r for r in use_local(root, root, parts=["part1"], progress=False).rows}
    assert (rows[key]["etag"], rows[key]["md5"]) == ("e", "m")


def test_cli_local(copy, tmp_path, monkeypatch, capsys):
    root, kept = copy
    monkeypatch.setattr(cli, "COMMANDS", {"download": "pipeline.sources.download_cli"})
    out = tmp_path / "raw"
    assert cli.main(["download", "--source", "local", "--local-root", str(root), "--out", str(out),
                     "--parts", "part2", "--no-progress"]) == 0
    assert [r["key"] for r in manifest(out)] == sorted(kept["part2"])
    assert cli.main(["download", "--source", "local", "--local-root", str(tmp_path / "nope"), "--out", str(out),
                     "--no-progress"]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_stage_local_branch(copy, tmp_path):
    from stages.download import run

    root, kept = copy
    opts = {"root": str(root), "parts": ["part1"], "partial": True, "flights": None, "workers": 2, "hash": True}
    run({"source": "local", "out": str(tmp_path / "raw"), "local": opts})
    assert [r["key"] for r in manifest(tmp_path / "raw")] == sorted(kept["part1"])


def test_the_local_source_imports_no_s3_library():
    import subprocess
    import sys

    code = ("import sys; import pipeline.sources.local, pipeline.sources.dispatch, pipeline.sources.download_cli, "
            "stages.download; bad = sorted(m for m in sys.modules if m.split('.')[0] in ('boto3', 'botocore')); "
            "print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[1],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
