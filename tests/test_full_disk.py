"""A full disk: with the outputs on a small filesystem (a size-limited tmpfs), download, shard and train stop with one
line naming the path and the space needed, leave nothing a later stage would take for finished, and once space is
freed complete with the bytes of a run that never ran out.

Mounting a tmpfs needs root (CI runs as root); elsewhere these tests skip, saying so."""

from __future__ import annotations

import hashlib
import os
import subprocess
import uuid
from pathlib import Path

import pytest
import yaml

from pipeline.core.atomic import DiskFullError, is_temporary
from tests.shard_tree import make_tree
from tests.test_frozen_features import _features, _train, detector, project  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
MiB = 2**20


class SmallDisk:
    """A tmpfs mounted at ``path``; ``resize`` frees space (remount), as a user deleting files would."""

    def __init__(self, path: Path, size: int):
        self.path = path
        path.mkdir(parents=True)
        run = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", f"aotdepth-{uuid.uuid4().hex[:8]}",
                              str(path)], capture_output=True, text=True)
        if run.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs at {path} (needs root: mount -t tmpfs -o size=...): "
                        f"{run.stderr.strip() or run.returncode}")

    def resize(self, size: int) -> None:
        subprocess.run(["mount", "-o", f"remount,size={size}", str(self.path)], check=True)

    def umount(self) -> None:
        subprocess.run(["umount", "-l", str(self.path)], check=False)


@pytest.fixture
def small_disk(tmp_path):
    disks: list[SmallDisk] = []

    def make(size: int, name: str = "disk") -> SmallDisk:
        if os.geteuid() != 0:
            pytest.skip("mounting a tmpfs needs root (mount -t tmpfs -o size=...); CI runs as root")
        disks.append(SmallDisk(tmp_path / name, size))
        return disks[-1]

    yield make
    for disk in disks:
        disk.umount()


def files(folder: Path) -> dict[str, str]:
    """relative path -> sha256 of every file below ``folder``."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def no_temporaries(folder: Path) -> None:
    left = [p for p in folder.rglob(".*") if is_temporary(p)]
    assert not left, f"temporary files left behind: {left}"


def error_line(err: str, stage: str) -> str:
    """The stage's one error line (progress bars share stderr, and an unfinished one leaves its line open)."""
    marker = f"{stage}: error: "
    lines = [ln[ln.index(marker):] for ln in err.replace("\r", "\n").splitlines() if marker in ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err, err
    return lines[0]


# -- download (the synthetic default) --------------------------------------------------------------------------------

SYNTH = {"seed": 3, "parts": ["part1", "part2", "part3"], "flights": 3, "seconds": 3.0, "width": 256, "height": 216,
         "hfov_deg": 7.09, "vfov_deg": 5.99, "workers": 2}


def _download(params: Path, out: Path) -> int:
    from stages import download

    params.write_text(yaml.safe_dump({"download": {"source": "synthetic", "out": str(out), "synthetic": SYNTH}}))
    return download.main(["--params", str(params)])


def test_download_stops_in_one_line_and_completes_to_the_same_bytes(small_disk, tmp_path, capsys):
    assert _download(tmp_path / "ref.yaml", tmp_path / "ref") == 0
    reference = files(tmp_path / "ref")
    size = sum((tmp_path / "ref" / k).stat().st_size for k in reference)
    disk = small_disk(size // 3)
    out = disk.path / "raw"
    capsys.readouterr()
    assert _download(tmp_path / "p.yaml", out) == 2
    line = error_line(capsys.readouterr().err, "download")
    assert line.startswith(f"download: error: {out}/") and ": no space left on device: " in line, line
    assert " needed, " in line and " free" in line, line
    assert not (out / "manifest.parquet").exists()       # ingest would refuse: no download manifest
    disk.resize(4 * size)
    assert _download(tmp_path / "p.yaml", out) == 0
    assert files(out) == reference
    no_temporaries(out)


def test_the_s3_source_refuses_a_selection_that_cannot_fit_and_names_a_file_that_filled_the_disk(small_disk):
    from pipeline.sources.journal import JOURNAL_NAME, Journal
    from pipeline.sources.s3.transfer import fetch_all, fetch_object
    from pipeline.sources.selection import RemoteObject

    from pipeline.aot.layout import image_key

    data = os.urandom(3 * MiB)
    obj = RemoteObject(image_key("part1", "a" * 32, 1550000000000000000), len(data), hashlib.md5(data).hexdigest())

    class Body:
        def iter_chunks(self, n):
            return (data[i:i + n] for i in range(0, len(data), n))

    class Client:
        def get_object(self, **kwargs):
            return {"Body": Body()}

    disk = small_disk(2 * MiB)
    journal = Journal(disk.path / JOURNAL_NAME)
    with pytest.raises(DiskFullError, match=rf"^{disk.path}: no space left on device: 3.0 MiB needed, 2.0 MiB free$"):
        fetch_all(Client(), "bucket", [obj], disk.path, journal, workers=1, progress=False)
    assert not any(disk.path.rglob("*.png*"))             # refused before anything was written
    with pytest.raises(DiskFullError) as err:              # past the check (a disk filled by another writer)
        fetch_object(Client(), "bucket", obj, disk.path, journal, attempts=1)
    assert str(err.value).startswith(f"{disk.path / obj.key}: no space left on device: 3.0 MiB needed"), err.value
    assert not (disk.path / obj.key).exists()            # only the .part, which a re-run resumes
    disk.resize(8 * MiB)
    row, status = fetch_object(Client(), "bucket", obj, disk.path, journal, attempts=1)
    assert status == "fetched" and (disk.path / obj.key).read_bytes() == data and row["verified"]


# -- shard ------------------------------------------------------------------------------------------------------------

def _shard(tmp: Path, tree: dict[str, Path], out: Path) -> int:
    from stages import shard

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["shard"] = {**params["shard"], "samples_per_shard": 4}
    (tmp / "params.yaml").write_text(yaml.safe_dump(params))
    return shard.main(["--params", str(tmp / "params.yaml"), "--curated", str(tree["curated"]), "--manifest",
                       str(tree["raw"] / "manifest.parquet"), "--out", str(out), "--metrics-out",
                       str(tmp / "shard.json")])


def test_shard_stops_before_writing_in_one_line_and_completes_to_the_same_bytes(small_disk, tmp_path, capsys):
    tree = make_tree(tmp_path / "tree")
    assert _shard(tmp_path, tree, tmp_path / "ref") == 0
    reference = files(tmp_path / "ref")
    size = sum((tmp_path / "ref" / k).stat().st_size for k in reference)
    disk = small_disk(size // 2)
    out = disk.path / "shards"
    capsys.readouterr()
    assert _shard(tmp_path, tree, out) == 2
    line = error_line(capsys.readouterr().err, "shard")
    assert line.startswith(f"shard: error: {out}: no space left on device: "), line
    assert not any(p.is_file() for p in disk.path.rglob("*")), "the shards were refused, yet files were written"
    disk.resize(4 * size)
    assert _shard(tmp_path, tree, out) == 0
    assert files(out) == reference


def test_a_tar_that_fills_the_disk_is_removed_and_named_with_its_size(small_disk):
    from pipeline.shards.tarwriter import TarWriter

    disk = small_disk(MiB)
    path = disk.path / "train-000000.tar"
    with pytest.raises(DiskFullError, match=rf"^{path}: no space left on device: 4.0 MiB needed, "):
        with TarWriter(path, size=4 * MiB) as tar:
            for i in range(8):
                tar.add(f"k{i}.png", os.urandom(MiB // 2 - 1024))
    assert list(disk.path.iterdir()) == []


# -- train (a depth head from its feature cache) ---------------------------------------------------------------------

@pytest.mark.slow
def test_train_stops_in_one_line_keeps_the_last_checkpoint_and_resumes_to_the_same_bytes(project, small_disk,
                                                                                          capsys):
    """Room for one checkpoint, not two: epoch 1's is written, epoch 2's (written beside it, then renamed) does
    not fit. The record stays absent (the seed is not kept), the checkpoint of epoch 1 intact; with space, the run
    resumes and writes the bytes of a run that never ran out."""
    from models.checkpoint import load_checkpoint

    assert _features() == 0
    assert _train("cls_ce") == 0
    reference = files(Path("results/checkpoints/cls_ce/seed0"))
    ckpt = Path("results/checkpoints/cls_ce/seed0/last.pt").stat().st_size
    for sub in ("checkpoints", "curves", "predictions"):
        Path(f"results/{sub}/cls_ce").rename(f"results/{sub}/cls_ce_ref")
    disk = small_disk(int(1.5 * ckpt))
    Path("results/checkpoints/cls_ce").symlink_to(disk.path)
    capsys.readouterr()
    assert _train("cls_ce") == 2
    line = error_line(capsys.readouterr().err, "train@cls_ce")
    last = disk.path / "seed0" / "last.pt"
    assert line.startswith(f"train@cls_ce: error: results/checkpoints/cls_ce/seed0/last.pt: no space left on "
                           f"device: {ckpt / MiB:.1f} MiB needed, "), line
    assert sorted(p.name for p in (disk.path / "seed0").iterdir()) == ["last.pt"]   # no record, no temporary file
    assert load_checkpoint(last)["epoch"] == 1
    disk.resize(4 * ckpt)
    assert _train("cls_ce") == 0
    assert "resuming" in capsys.readouterr().out
    assert files(disk.path / "seed0") == reference
