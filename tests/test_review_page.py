"""The review page (pipeline/review/page.py, stage ``review``): items, crops, determinism, and a real browser.

The fixture is tiny: two flights, one glitch run (fixed), one range jump and one placeholder track (flagged), one
decision (a redrawn box) and two suspects. The browser test opens the page from disk in Debian's chromium through
playwright; it skips without /usr/bin/chromium unless AOTDEPTH_REQUIRE_BROWSER=1 (CI), where it fails instead.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import time
from pathlib import Path

import cv2
import numpy as np
import polars as pl
import pytest

from pipeline.aot import image_key
from pipeline.curation.decisions import apply_decisions, read_decisions
from pipeline.curation.rules import fmt
from pipeline.curation.schemas import CURATED_OBJECTS, LABEL_FIXES, conform
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import ParamsError, project_section
from pipeline.curation.decisions import COLUMNS as DECISION_HEADER
from pipeline.review.page import ReviewOptions, build_page, read_audit, review_options
from pipeline.review.queue import read_queue as read_suspects
from tests.stage_cmds import dvc_argv

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SCREENSHOT = ROOT / "build" / "screenshots" / "review_page.png"
FA, FB = "0123456789abcdef0123456789abcdef", "fedcba9876543210fedcba9876543210"
T0 = 1_600_000_000_000_000_000
GLITCH = range(5, 15)
OLD_BOX, NEW_BOX = "30.0,20.0,6.0,6.0", "29.0,19.0,8.0,8.0"
DECISION_LINE = 'part1,{fb},3,Bird1,set_box,,29 19 8 8,"box too small, redrawn",ann'.format(fb=FB)


def _raw(frame: int) -> float:
    if frame in GLITCH:
        return 3.0 if frame % 2 else 900.0
    return 500.0 - 2 * frame


def make_fixture(root: Path) -> dict:
    """Frames, fixed objects, audit, decisions file, suspects and the PNGs under ``root``."""
    frames, objects = [], []
    for fid, n in ((FA, 30), (FB, 10)):
        for f in range(n):
            t = T0 + f * 100_000_000
            frames.append({"part": "part1", "flight_id": fid, "frame": f, "time_ns": t,
                           "img_name": Path(image_key("part1", fid, t)).name, "width": 64, "height": 48,
                           "n_objects": 1})
            path = root / "raw" / image_key("part1", fid, t)
            path.parent.mkdir(parents=True, exist_ok=True)
            image = np.full((48, 64), 90 + f, np.uint8)
            image[15:23, 20:30] = 20          # the Airplane1 box
            cv2.imwrite(str(path), image)
    for f in range(30):
        raw = _raw(f)
        objects.append({"part": "part1", "flight_id": FA, "frame": f, "time_ns": T0 + f * 100_000_000,
                        "object_id": "Airplane1", "class": "Airplane", "x": 20.0, "y": 15.0, "w": 10.0, "h": 8.0,
                        "range_m": None if f in GLITCH else raw, "planned": True, "is_above_horizon": 1,
                        "range_m_raw": raw, "placeholder_box": False})
    for f in range(10):
        x, y, w, h = (29.0, 19.0, 8.0, 8.0) if f == 3 else (30.0, 20.0, 6.0, 6.0)
        objects.append({"part": "part1", "flight_id": FB, "frame": f, "time_ns": T0 + f * 100_000_000,
                        "object_id": "Bird1", "class": "Bird", "x": x, "y": y, "w": w, "h": h, "range_m": None,
                        "planned": False, "is_above_horizon": 1, "range_m_raw": None, "placeholder_box": f != 3})
    rows = [("part1", FA, f, "Airplane1", "Airplane", "glitch_run", "fixed", "range_m", fmt(_raw(f)), "null")
            for f in GLITCH]
    rows.append(("part1", FA, 20, "Airplane1", "Airplane", "range_jump", "flagged", "range_m", "462.0", "460.0"))
    rows += [("part1", FB, f, "Bird1", "Bird", "placeholder_box", "flagged", "bb", OLD_BOX, OLD_BOX) for f in range(10)]
    cols = ["part", "flight_id", "frame", "object_id", "class", "rule", "action", "field", "before", "after"]
    rule_audit = pl.DataFrame(rows, schema=cols, orient="row")
    review = pl.DataFrame([("part1", FB, 3, "Bird1", "Bird", "review:set_box", "fixed", "bb", OLD_BOX, NEW_BOX,
                            "ann", "box too small, redrawn", 2)],
                          schema=[*cols, "reviewer", "reason", "decision_line"], orient="row")
    audit = pl.concat([rule_audit, review], how="diagonal").sort("part", "flight_id", "frame", "object_id", "rule")
    suspects = pl.DataFrame({
        "rank": [1, 2], "part": ["part1", "part1"], "flight_id": [FA, FB], "frame": [22, None],
        "object_id": ["Airplane1", "Bird1"], "class": ["Airplane", "Bird"], "split": ["train", None],
        "source": ["physics", "model"], "check": ["size_vs_range", "detector_disagrees"], "score": [0.9, 0.4],
        "evidence": ["box 10 x 8 px at 456 m: 3x too large", "detector says Drone (0.8) on 7 of 10 frames"],
        "suggested_action": ["remove_range", "set_class"], "suggested_value": [None, "Drone"],
        "checks": ["size_vs_range", "detector_disagrees"],
        "decisions": [[{"frame": 22, "action": "remove_range", "value": None}],
                      [{"frame": None, "action": "set_class", "value": "Drone"}]],
    }, schema_overrides={"frame": pl.Int64, "rank": pl.Int64, "decisions": pl.List(pl.Struct(
        {"frame": pl.Int64, "action": pl.String, "value": pl.String}))})
    decisions = root / "decisions.csv"
    decisions.write_text(",".join(DECISION_HEADER) + "\n" + DECISION_LINE + "\n", encoding="utf-8")
    paths = {"audit": root / "label_fixes.parquet", "suspects": root / "suspects.parquet",
             "objects": root / "objects_fixed.parquet", "frames": root / "frames.parquet"}
    audit.write_parquet(paths["audit"])
    suspects.write_parquet(paths["suspects"])
    pl.DataFrame(objects).write_parquet(paths["objects"])
    pl.DataFrame(frames).write_parquet(paths["frames"])
    return {**paths, "decisions": decisions, "raw": root / "raw", "rule_audit": rule_audit}


def build(fx: dict, out: Path, **opts) -> dict:
    return build_page(read_audit(fx["audit"]), read_suspects(fx["suspects"]), pl.read_parquet(fx["objects"]),
                      pl.read_parquet(fx["frames"]), fx["raw"], out, ReviewOptions(**opts), decisions=fx["decisions"])


def page_data(out: Path) -> dict:
    text = (out / "index.html").read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="review-data">(.*?)</script>', text, re.S)
    return json.loads(m.group(1))


@pytest.fixture
def fx(tmp_path):
    return make_fixture(tmp_path / "in")


def test_items_group_runs_and_order_fixes_then_suspects(fx, tmp_path):
    stats = build(fx, tmp_path / "page")
    assert stats == {"items": 6, "shown": 6, "left_out": 0, "crops": 7, "crops_missing": 0}
    items = page_data(tmp_path / "page")["items"]
    assert [(it["kind"], it["check"]) for it in items] == [
        ("fix", "glitch_run"), ("fix", "review:set_box"), ("suspect", "size_vs_range"),
        ("suspect", "detector_disagrees"), ("flag", "range_jump"), ("flag", "placeholder_box")]
    glitch = items[0]
    assert glitch["frames"] == list(GLITCH)                  # one item for the run, not ten
    assert [(g["action"], g["rule"], g["frames"]) for g in glitch["rows"]] == [
        ("accept", "glitch_run", [None]), ("reject", "glitch_run", [None])]
    jump = items[4]
    assert [(g["action"], g["frames"]) for g in jump["rows"]] == [("accept", [None]), ("reject", [None]),
                                                                   ("remove_range", [20])]
    decided = items[1]
    assert decided["rows"] == [{"text": DECISION_LINE, "line": 2}]   # its own line of the decisions file
    assert "ann" in decided["evidence"] and "line 2" in decided["evidence"]
    assert [c["label"] for c in decided["crops"]] == ["before", "after"]   # the old and the new box
    assert decided["crops"][0]["src"] != decided["crops"][1]["src"]
    suspect = items[3]
    assert suspect["rows"] == [{"frames": [None], "action": "set_class", "rule": "", "value": "Drone",
                                "reason": "suspect detector_disagrees: confirmed"}]
    assert suspect["crops"][0]["label"] == "frame 5"         # whole track: its middle frame
    track = page_data(tmp_path / "page")["tracks"][f"part1/{FA}/Airplane1"]
    assert track["raw"][5] == 3.0 and track["raw"][6] == 900.0 and track["fixed"][5] is None and track["ruled"] == [*GLITCH, 20]


def test_static_page_is_relative_complete_and_deterministic(fx, tmp_path):
    build(fx, tmp_path / "a")
    build(fx, tmp_path / "b")
    build(fx, tmp_path / "a")                              # a rebuild over an existing page changes nothing
    text = (tmp_path / "a" / "index.html").read_text(encoding="utf-8")
    links = re.findall(r'(?:src|href)="([^"]*)"', text)
    assert all(not re.match(r"[a-z]+:(?!,)", link) and not link.startswith("/") for link in links), links
    assert str(tmp_path) not in text and "http://" not in text.replace("http://www.w3.org/2000/svg", "")
    srcs = {c["src"] for it in page_data(tmp_path / "a")["items"] for c in it["crops"] if c["src"]}
    files = {f"crops/{p.name}" for p in (tmp_path / "a" / "crops").iterdir()}
    assert srcs == files and len(files) == 7
    for rel in ["index.html", *sorted(files)]:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def test_cap_says_how_many_were_left_out(fx, tmp_path):
    stats = build(fx, tmp_path / "page", max_items=2)
    assert (stats["shown"], stats["left_out"]) == (2, 4)
    data = page_data(tmp_path / "page")
    assert [it["kind"] for it in data["items"]] == ["fix", "fix"]
    assert "4 left out (review.max_items = 2" in (tmp_path / "page" / "index.html").read_text(encoding="utf-8")


def test_missing_image_is_said_on_the_page(fx, tmp_path):
    (fx["raw"] / image_key("part1", FA, T0 + 5 * 100_000_000)).unlink()
    stats = build(fx, tmp_path / "page")
    glitch = page_data(tmp_path / "page")["items"][0]
    assert stats["crops_missing"] == 1
    assert glitch["crops"] == [{"label": "frame 5", "src": None,
                                "note": f"image missing: {image_key('part1', FA, T0 + 5 * 100_000_000)}"}]


def test_bad_inputs_and_params_are_clear_errors(fx, tmp_path):
    pl.read_parquet(fx["audit"]).drop("rule").write_parquet(tmp_path / "bad.parquet")
    with pytest.raises(AOTFormatError, match=r"bad\.parquet: missing column\(s\) \['rule'\]"):
        read_audit(tmp_path / "bad.parquet")
    pl.read_parquet(fx["suspects"]).drop("score").write_parquet(tmp_path / "bad_s.parquet")
    with pytest.raises(AOTFormatError, match=r"bad_s\.parquet: not a suspects queue: column\(s\) score missing"):
        read_suspects(tmp_path / "bad_s.parquet")
    with pytest.raises(AOTFormatError, match="not found"):
        read_suspects(tmp_path / "none.parquet")
    with pytest.raises(ParamsError, match="max_items: must be at least 1"):
        review_options({"max_items": 0})
    with pytest.raises(ParamsError, match="unknown key"):
        review_options({"max_item": 3})
    with pytest.raises(ParamsError, match="expected int"):
        review_options({"max_items": 2.5})


def test_audit_without_decision_columns_still_builds(fx, tmp_path):
    fx["rule_audit"].write_parquet(fx["audit"])           # an audit from before the decisions existed
    stats = build(fx, tmp_path / "page")
    assert stats["items"] == 5


def test_defaults_are_the_params_file():
    assert review_options(project_section("review")) == ReviewOptions()


def test_stage_writes_the_page_and_fails_cleanly(fx, tmp_path, monkeypatch, capsys):
    from pipeline.curation.rules import FixLabelsOptions
    from stages import review
    work = tmp_path / "work"   # the inputs where dvc.yaml's review cmd names them
    decisions = FixLabelsOptions().decisions      # the stage reads params fix_labels.decisions (absent: the default)
    for rel, src in (("data/curated/label_fixes.parquet", fx["audit"]), ("results/review/suspects.parquet", fx["suspects"]),
                     ("data/interim/objects_fixed.parquet", fx["objects"]), ("data/interim/frames.parquet", fx["frames"]),
                     (decisions, fx["decisions"])):
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        (work / rel).write_bytes(Path(src).read_bytes())
    (work / "data/raw").parent.mkdir(parents=True, exist_ok=True)
    fx["raw"].rename(work / "data/raw")
    (work / "params.yaml").write_text(f"review:\n  max_items: 4\nfix_labels:\n  decisions: {decisions}\n",
                                      encoding="utf-8")
    monkeypatch.chdir(work)
    assert review.main(dvc_argv("review")) == 0
    assert "4 of 6 items (2 left out), 5 crops" in capsys.readouterr().out
    assert (work / "results/review/page" / "index.html").is_file()
    (work / "params.yaml").write_text(f"review:\n  max_items: -1\nfix_labels:\n  decisions: {decisions}\n",
                                      encoding="utf-8")
    assert review.main(dvc_argv("review")) == 2
    assert "review: error: review.max_items" in capsys.readouterr().err


# -------------------------------------------------------------------------------------------------- the browser

def _playwright():
    reason = None
    if not CHROMIUM.exists():
        reason = f"{CHROMIUM} is missing (apt-get install chromium; `make browser` installs it)"
    else:
        try:
            from playwright.sync_api import sync_playwright
            return sync_playwright
        except ImportError:
            reason = "playwright is not installed (pip install -e .[test])"
    if os.environ.get("AOTDEPTH_REQUIRE_BROWSER") == "1":
        pytest.fail(f"AOTDEPTH_REQUIRE_BROWSER=1 but {reason}")
    pytest.skip(reason)


def _valid_decisions(text: str, fx: dict, tmp_path: Path) -> list:
    """The rows as the decisions file: the contract's header, and fix_labels' own reader and matcher accept them."""
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == list(DECISION_HEADER) and all(len(r) == len(DECISION_HEADER) for r in rows)
    path = tmp_path / "copied.csv"
    path.write_text(text, encoding="utf-8")
    decisions = read_decisions(path)
    objects = conform(pl.read_parquet(fx["objects"]).to_arrow(), CURATED_OBJECTS)
    audit = conform(pl.concat([fx["rule_audit"], pl.DataFrame(schema={"reviewer": pl.String, "reason": pl.String,
                                                                      "decision_line": pl.Int64})],
                              how="diagonal").to_arrow(), LABEL_FIXES)
    apply_decisions(objects, audit, decisions, str(path))   # raises on a row that matches nothing or no fired rule
    return decisions


def test_page_in_headless_chromium(fx, tmp_path):
    sync_playwright = _playwright()
    out = tmp_path / "page"
    build(fx, out)
    started = time.perf_counter()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(viewport={"width": 1280, "height": 1000}, accept_downloads=True)
            context.grant_permissions(["clipboard-read", "clipboard-write"])
            page = context.new_page()
            problems = []
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}")
                    if m.type in ("error", "warning") else None)
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url}"))
            page.goto((out / "index.html").as_uri())
            page.wait_for_selector("body[data-ready='1']", timeout=10_000)
            visible = lambda: page.locator("article.item:not([hidden])").count()
            assert page.locator("article.item").count() == 6 and visible() == 6
            assert page.inner_text("#shown") == "6 of 6 shown"
            assert page.evaluate("[...document.images].every(i => i.complete && i.naturalWidth === 192)")

            page.select_option("#f-rule", "glitch_run")
            assert visible() == 1
            page.select_option("#f-rule", "")
            page.select_option("#f-flight", f"part1/{FB}")
            assert visible() == 3                             # the placeholder track, the decision, a suspect
            page.select_option("#f-source", "model/detector_disagrees")
            assert visible() == 1
            page.select_option("#f-source", "")
            page.select_option("#f-flight", "")
            page.fill("#f-text", "too large")
            assert visible() == 1 and page.locator("article.item:not([hidden]) h2").inner_text().startswith("Airplane1")
            page.fill("#f-text", "")
            assert visible() == 6

            # Copy: the real clipboard (permission granted above); the reviewer's name and reason need quoting.
            page.fill("#reviewer", 'Zoë "QA", team 2')
            glitch = page.locator("#item-0")
            glitch.locator("input.reason").fill("run of 0 m / 900 m steps, clearly bogus")
            glitch.locator("button.copy[data-action='accept']").click()
            page.wait_for_selector("#item-0 button.copy[data-copied]")
            copied = page.evaluate("navigator.clipboard.readText()")
            assert copied == glitch.locator("button.copy[data-action='accept']").get_attribute("data-copied")
            header = ",".join(DECISION_HEADER) + "\n"
            (d,) = _valid_decisions(header + copied + "\n", fx, tmp_path)
            assert (d.part, d.flight_id, d.frame, d.object_id, d.action, d.rule, d.value) == (
                "part1", FA, None, "Airplane1", "accept", "glitch_run", None)
            assert (d.reason, d.reviewer) == ("run of 0 m / 900 m steps, clearly bogus", 'Zoë "QA", team 2')

            # Download selected: the reject of the glitch fix and the suspect's suggested class.
            glitch.locator("input.pick").nth(1).check()
            page.locator("#item-3 input.pick").check()
            assert page.inner_text("#n-selected") == "2"
            with page.expect_download() as info:
                page.click("#download")
            assert info.value.suggested_filename == "decisions_selected.csv"
            text = Path(info.value.path()).read_text(encoding="utf-8")
            got = [(d.action, d.rule, d.frame, d.value) for d in _valid_decisions(text, fx, tmp_path)]
            assert got == [("reject", "glitch_run", None, None), ("set_class", None, None, "Drone")]

            SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            page.add_style_tag(content="header { position: static; }")   # a full-page shot of a sticky header
            page.screenshot(path=str(SCREENSHOT), full_page=True)
            assert not problems, problems
        finally:
            browser.close()
    print(f"browser test: {time.perf_counter() - started:.1f} s")
