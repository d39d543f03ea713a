"""COCO and YOLO exports of the curated splits (pipeline/export/): pycocotools reads them and scores the ground
truth against itself at 1.0, YOLO labels round-trip to the boxes, ids and bytes are deterministic, bad input errors."""

from __future__ import annotations

import contextlib
import io
import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from pipeline.aot.classes import CLASSES
from pipeline.cli import main as cli_main
from pipeline.core.errors import AOTFormatError
from pipeline.export.exports import export_config, run_exports
from pipeline.export.split_tables import image_id_map, load_split_tables
from pipeline.export.yolo import parse_label_line
from pipeline.metrics.coco import _categories as scored_categories
from pipeline.core.params import ParamsError, project_section
from pipeline.shards.manifest import build_manifest, write_manifest
from tests.shard_tree import FLIGHT_B, FLIGHT_C, make_tree
from tests.stage_cmds import dvc_argv


@pytest.fixture()
def tree(tmp_path):
    return make_tree(tmp_path / "src")


def _export(tree, out, *formats, images="none", shards=None, splits=("train", "val", "test")):
    return run_exports(out, formats=formats or ("coco", "yolo"), splits=splits, curated=tree["curated"],
                       raw=tree["raw"], images=images, shards=shards)


def _coco(path: Path) -> COCO:
    with contextlib.redirect_stdout(io.StringIO()):
        return COCO(str(path))


def _self_eval(gt: COCO) -> COCOeval:
    dets = [{"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "score": 1.0}
            for a in gt.dataset["annotations"]]
    with contextlib.redirect_stdout(io.StringIO()):
        ev = COCOeval(gt, gt.loadRes(dets), "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return ev


def test_coco_loads_and_scores_itself_at_one(tree, tmp_path):
    _export(tree, tmp_path / "out", "coco")
    objects = pq.read_table(tree["curated"] / "objects.parquet").to_pylist()
    for split in ("train", "val", "test"):
        gt = _coco(tmp_path / "out" / "coco" / f"{split}.json")
        assert len(gt.dataset["annotations"]) > 0
        ev = _self_eval(gt)
        assert ev.stats[0] == pytest.approx(1.0) and ev.stats[1] == pytest.approx(1.0)
    gt = _coco(tmp_path / "out" / "coco" / "train.json")
    # the train split holds FLIGHT_A in two parts and FLIGHT_D: all their frames, empty ones included
    keys = [im["key"] for im in gt.dataset["images"]]
    assert keys == sorted(keys) and len(keys) == 15
    assert [im["id"] for im in gt.dataset["images"]] == list(range(1, 16))
    assert any(not gt.getAnnIds(imgIds=[im["id"]]) for im in gt.dataset["images"])   # an empty frame is an image
    frames = {(f["part"], f["flight_id"], f["frame"]): f for f in
              pq.read_table(tree["curated"] / "frames.parquet").to_pylist()}
    for im in gt.dataset["images"]:
        f = frames[(im["part"], im["flight_id"], im["frame"])]
        assert im["file_name"] == f"{f['part']}/Images/{f['flight_id']}/{f['img_name']}"
        assert (im["width"], im["height"], im["time_ns"]) == (f["width"], f["height"], f["time_ns"])
    assert (tree["raw"] / im["file_name"]).is_file()
    assert gt.dataset["categories"] == scored_categories()   # the ids evaluate scores with
    assert [c["name"] for c in gt.dataset["categories"]] == list(CLASSES)
    train = {(o["part"], o["flight_id"], o["frame"], o["object_id"]): o for o in objects
             if o["flight_id"] not in (FLIGHT_B, FLIGHT_C)}
    assert len(gt.dataset["annotations"]) == len(train)
    by_image = {im["id"]: im for im in gt.dataset["images"]}
    for a in gt.dataset["annotations"]:
        img = by_image[a["image_id"]]
        o = train[(img["part"], img["flight_id"], img["frame"], a["object_id"])]
        assert a["bbox"] == [o["x"], o["y"], o["w"], o["h"]] and a["area"] == o["w"] * o["h"]
        assert a["iscrowd"] == 0 and CLASSES[a["category_id"] - 1] == o["class"]
        assert a["range_m"] == o["range_m"] and a["range_m_raw"] == o["range_m_raw"]
        assert (a["planned"], a["placeholder_box"], a["is_above_horizon"]) == (
            o["planned"], o["placeholder_box"], o["is_above_horizon"])
    assert any(a["range_m"] is None for a in gt.dataset["annotations"])   # unplanned objects: null, not NaN


def test_fixes_come_from_the_audit_by_object(tree, tmp_path):
    fixes = pq.read_table(tree["curated"] / "label_fixes.parquet").to_pylist()
    _export(tree, tmp_path / "out", "coco")
    flagged = {(f["part"], f["flight_id"], f["frame"], f["object_id"]): f["rule"] for f in fixes}
    seen = 0
    for split in ("train", "val", "test"):
        data = json.loads((tmp_path / "out" / "coco" / f"{split}.json").read_text())
        images = {im["id"]: im for im in data["images"]}
        for a in data["annotations"]:
            im = images[a["image_id"]]
            rule = flagged.get((im["part"], im["flight_id"], im["frame"], a["object_id"]))
            assert a["fixes"] == ([rule] if rule else [])
            seen += bool(rule)
    objects = {(o["part"], o["flight_id"], o["frame"], o["object_id"])
               for o in pq.read_table(tree["curated"] / "objects.parquet").to_pylist()}
    assert seen == len(set(flagged) & objects) == 1   # every audit row of a curated object lands on it
    # (the tree's tiny_box row names a Bird2 its frame does not hold: an audit row of no curated object)


def test_yolo_labels_round_trip_to_the_boxes(tree, tmp_path):
    out = tmp_path / "out"
    _export(tree, out, "coco", "yolo")
    data = yaml.safe_load((out / "yolo" / "data.yaml").read_text())
    assert data["names"] == dict(enumerate(CLASSES)) and data["path"] == "."
    assert (data["train"], data["val"], data["test"]) == ("images/train", "images/val", "images/test")
    worst, lines_seen, empty = 0.0, 0, 0
    for split in ("train", "val", "test"):
        coco = json.loads((out / "coco" / f"{split}.json").read_text())
        ranges = (out / "yolo" / "ranges" / f"{split}.csv").read_text().splitlines()
        assert ranges[0] == "key,line,object_id,range_m,range_m_raw,placeholder_box,fixes"
        ranges_by_line = {(r.split(",")[0], int(r.split(",")[1])): r.split(",") for r in ranges[1:]}
        assert len(ranges_by_line) == len(coco["annotations"])
        labels = sorted(p.name for p in (out / "yolo" / "labels" / split).iterdir())
        assert labels == sorted(f"{im['key']}.txt" for im in coco["images"])
        for im in coco["images"]:
            anns = [a for a in coco["annotations"] if a["image_id"] == im["id"]]
            text = (out / "yolo" / "labels" / split / f"{im['key']}.txt").read_text()
            lines = text.splitlines()
            empty += text == ""
            assert len(lines) == len(anns)
            for i, (line, a) in enumerate(zip(lines, anns)):
                name, *box = parse_label_line(line, im["width"], im["height"])
                assert name == CLASSES[a["category_id"] - 1]
                worst = max(worst, float(np.max(np.abs(np.subtract(box, a["bbox"])))) / max(im["width"], im["height"]))
                row = ranges_by_line[(im["key"], i + 1)]
                assert row[2] == a["object_id"]
                assert (float(row[3]) if row[3] else None) == a["range_m"]
                lines_seen += 1
    assert lines_seen > 0 and empty > 0
    assert worst <= 1e-6


def test_same_inputs_same_bytes_and_no_stale_files(tree, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _export(tree, a)
    _export(tree, b)

    def files(root):
        return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}

    assert files(a) == files(b) and len(files(a)) > 20
    # a label file nobody wrote any more disappears on re-export of its split
    stale = a / "yolo" / "labels" / "test" / "part9_stale_000000.txt"
    stale.write_text("0 0.5 0.5 0.1 0.1\n")
    _export(tree, a, "yolo", splits=("test",))
    assert not stale.exists() and files(a) == files(b)
    assert str(tmp_path) not in "".join(v.decode() for v in files(a).values())   # no absolute path inside


def test_images_link_and_copy(tree, tmp_path):
    summaries = _export(tree, tmp_path / "l", images="link", splits=("test",))
    assert [s["images_placed"] for s in summaries] == [5, 5]
    coco = json.loads((tmp_path / "l" / "coco" / "test.json").read_text())
    for im in coco["images"]:
        link = tmp_path / "l" / "coco" / "images" / "test" / im["file_name"]
        assert link.is_symlink() and not os.path.isabs(os.readlink(link))
        assert link.read_bytes() == (tree["raw"] / im["file_name"]).read_bytes()
        ylink = tmp_path / "l" / "yolo" / "images" / "test" / f"{im['key']}.png"
        assert ylink.is_symlink() and ylink.resolve() == (tree["raw"] / im["file_name"]).resolve()
    _export(tree, tmp_path / "c", "yolo", images="copy", splits=("test",))
    copies = sorted((tmp_path / "c" / "yolo" / "images" / "test").iterdir())
    assert len(copies) == 5 and not any(p.is_symlink() for p in copies)
    # a missing image is an error naming it
    gone = tree["raw"] / coco["images"][2]["file_name"]
    gone.unlink()
    with pytest.raises(AOTFormatError, match=coco["images"][2]["key"].split("_")[1]) as err:
        _export(tree, tmp_path / "m", "yolo", images="copy", splits=("test",))
    assert "image not found" in str(err.value)


def test_quarantined_frames_are_flagged_from_the_shard_manifest(tree, tmp_path):
    keys = image_id_map(tree["curated"], "test")
    shards = tmp_path / "shards"
    for split in ("train", "val", "test"):
        (shards / split).mkdir(parents=True)
        q = [{"key": keys[3], "part": "part1", "flight_id": FLIGHT_C, "frame": 0, "img_name": "x.png",
              "reason": "missing", "detail": ""}] if split == "test" else []
        write_manifest(shards / split, build_manifest(split, [], q, {}))
    tables = load_split_tables(tree["curated"], "test")
    gone = tree["raw"] / f"part1/Images/{FLIGHT_C}/{tables.frames[2]['img_name']}"
    gone.unlink()   # image_id 3: the quarantined one
    summaries = _export(tree, tmp_path / "out", images="link", shards=shards, splits=("test",))
    assert [(s["images_placed"], s["images_missing"]) for s in summaries] == [(4, 1), (4, 1)]
    coco = json.loads((tmp_path / "out" / "coco" / "test.json").read_text())
    assert [im["quarantined"] for im in coco["images"]] == [None, None, "missing", None, None]
    assert len(coco["images"]) == 5   # still listed (its labels are curated), only its image is absent
    with pytest.raises(AOTFormatError, match="manifest.json: file not found"):
        _export(tree, tmp_path / "o2", "coco", shards=tmp_path / "nowhere", splits=("test",))


def test_cli_writes_both_formats_and_errors_exit_2(tree, tmp_path, capsys):
    out = tmp_path / "cli"
    assert cli_main(["export", "--format", "coco", "--format", "yolo", "--split", "val", "--out", str(out),
                     "--curated", str(tree["curated"]), "--raw", str(tree["raw"]), "--shards", "none"]) == 0
    text = capsys.readouterr().out
    assert "export coco val: 5 images" in text and "export yolo val: 5 images" in text
    assert (out / "coco" / "val.json").is_file() and not (out / "coco" / "train.json").exists()
    assert cli_main(["export", "--format", "coco", "--out", str(out), "--curated", str(tmp_path / "nope"),
                     "--shards", "none"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("aotdepth export: error: ") and "nope/splits.csv: file not found" in err
    assert err.count("\n") == 1
    # a frame's object with an unknown class names the file and row
    objects = pq.read_table(tree["curated"] / "objects.parquet")
    classes = objects.column("class").to_pylist()
    classes[0] = "Zeppelin"
    pq.write_table(objects.set_column(objects.schema.get_field_index("class"), "class",
                                      pa.array(classes)), tree["curated"] / "objects.parquet")
    assert cli_main(["export", "--format", "coco", "--out", str(out), "--curated", str(tree["curated"]),
                     "--shards", "none", "--split", "train"]) == 2
    err = capsys.readouterr().err
    assert "objects.parquet: row 0: unknown class 'Zeppelin'" in err
    with pytest.raises(SystemExit):
        cli_main(["export", "--format", "voc", "--out", str(out)])


def test_export_params_are_strict_and_the_project_section_parses():
    cfg = export_config(project_section("export"))
    assert cfg.formats == ("coco", "yolo") and cfg.splits == ("train", "val", "test") and cfg.images == "none"
    assert cfg == export_config({})
    with pytest.raises(ParamsError, match="unknown key"):
        export_config({"format": ["coco"]})
    with pytest.raises(ParamsError, match="export.images"):
        export_config({"images": "hardlink"})
    with pytest.raises(ParamsError, match="export.formats"):
        export_config({"formats": ["coco", "voc"]})


def test_export_stage_writes_data_exports(tree, tmp_path, monkeypatch, capsys):
    from stages import export as stage

    work = tmp_path / "work"
    (work / "data").mkdir(parents=True)
    os.symlink(tree["curated"], work / "data" / "curated")
    os.symlink(tree["raw"], work / "data" / "raw")
    (work / "params.yaml").write_text("export: {formats: [yolo], splits: [test], quarantine_flags: false}\n")
    (work / "data" / "exports" / "coco").mkdir(parents=True)   # a format dropped from params: removed
    monkeypatch.chdir(work)
    assert stage.main(dvc_argv("export")) == 0
    assert "export: yolo test: 5 images" in capsys.readouterr().out
    assert sorted(p.name for p in (work / "data" / "exports").iterdir()) == ["yolo"]
    (work / "params.yaml").write_text("export: {images: symlink}\n")
    assert stage.main(dvc_argv("export")) == 2
    assert capsys.readouterr().err.startswith("export: error: params.yaml: export.images")


def test_stage_and_cli_answer_help(tmp_path, monkeypatch, capsys):
    from stages import export as stage

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as done:
        stage.main(["--help"])
    assert done.value.code == 0 and capsys.readouterr().out.startswith("usage: python -m stages.export")
    with pytest.raises(SystemExit) as done:
        cli_main(["export", "--help"])
    assert done.value.code == 0 and "--images {none,link,copy}" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []
