"""bench.bench_reference without the reference installed: the one-line skip, the sys.path set-up (the torchvision
stand-in only there, only when no real torchvision exists), the stand-in's NMS, and the shared random batch."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest
import torch

from bench import bench_reference as br


@pytest.fixture
def clean_imports(monkeypatch):
    """sys.path and the modules the tests import through it are restored afterwards."""
    monkeypatch.setattr(sys, "path", list(sys.path))
    before = {k: v for k, v in sys.modules.items() if k.split(".")[0] in ("torchvision", "yolox")}
    for k in before:
        monkeypatch.delitem(sys.modules, k)
    yield
    for k in [k for k in sys.modules if k.split(".")[0] in ("torchvision", "yolox")]:
        del sys.modules[k]
    sys.modules.update(before)
    importlib.invalidate_caches()


def _fake_env(root: Path, version: str = br.YOLOX_VERSION) -> Path:
    pkg = root / br.YOLOX_DIR / "yolox"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(f'__version__ = "{version}"\n')
    (root / "site").mkdir()
    (root / ".ready").write_text("")
    return root


def test_without_the_environment_it_says_how_to_make_it_in_one_line_and_exits_0(tmp_path, capsys):
    assert br.main(["--bench-env", str(tmp_path / "absent")]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and "make bench-env" in out and "nothing measured" in out
    assert "yolox" not in sys.modules


def test_an_incomplete_environment_counts_as_missing(tmp_path):
    env = _fake_env(tmp_path / "env")
    assert br.missing_env(env) is None
    (env / ".ready").unlink()  # an interrupted `make bench-env`
    assert "make bench-env" in br.missing_env(env)


def test_importing_the_bench_leaves_sys_path_alone():
    assert str(br.SHIMS) not in sys.path
    assert not any(".bench-env" in p for p in sys.path)


def test_the_reference_paths_come_first_and_the_stand_in_serves_torchvision(tmp_path, clean_imports):
    if br.real_torchvision():
        pytest.skip("a real torchvision is installed: the stand-in stays off")
    env = _fake_env(tmp_path / "env")
    added = br.add_reference_paths(env)
    assert sys.path[:3] == added == [str(env / br.YOLOX_DIR), str(env / "site"), str(br.SHIMS)]
    import torchvision
    from torchvision.ops import batched_nms, nms  # noqa: F401  (what the reference imports)

    assert torchvision.SHIM and Path(torchvision.__file__).is_relative_to(br.SHIMS)
    assert br.import_reference(env).__version__ == br.YOLOX_VERSION
    assert br.add_reference_paths(env) == added and sys.path.count(str(br.SHIMS)) == 1  # idempotent


def test_a_reference_of_another_version_is_refused(tmp_path, clean_imports):
    env = _fake_env(tmp_path / "env", version="0.2.0")
    with pytest.raises(RuntimeError, match=r"imported yolox 0\.2\.0 .*`make bench-env`"):
        br.import_reference(env)


def _ops():
    sys.path.insert(0, str(br.SHIMS))
    return importlib.import_module("torchvision.ops")


def _greedy(boxes, scores, thr):
    """The definition, one pair at a time."""
    def iou(a, b):
        w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
        h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
        u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - w * h
        return w * h / u
    keep = []
    for i in sorted(range(len(scores)), key=lambda i: -scores[i]):
        if all(iou(boxes[i], boxes[k]) <= thr for k in keep):
            keep.append(i)
    return keep


def test_the_stand_in_nms_keeps_what_greedy_nms_keeps(clean_imports):
    ops = _ops()
    g = torch.Generator().manual_seed(3)
    xy = torch.rand(60, 2, generator=g) * 100
    boxes = torch.cat((xy, xy + 5 + torch.rand(60, 2, generator=g) * 30), 1)
    scores = torch.rand(60, generator=g)
    for thr in (0.3, 0.5, 0.7):
        assert ops.nms(boxes, scores, thr).tolist() == _greedy(boxes.tolist(), scores.tolist(), thr)
    assert ops.nms(boxes[:0], scores[:0], 0.5).numel() == 0


def test_the_stand_in_batched_nms_never_suppresses_across_classes(clean_imports):
    ops = _ops()
    boxes = torch.tensor([[0.0, 0, 10, 10], [0, 0, 10, 10], [1, 1, 10, 10], [50, 50, 60, 60]])
    scores = torch.tensor([0.9, 0.8, 0.7, 0.6])
    classes = torch.tensor([0, 1, 0, 1])
    assert ops.batched_nms(boxes, scores, classes, 0.5).tolist() == [0, 1, 3]
    assert ops.nms(boxes, scores, 0.5).tolist() == [0, 3]
    assert ops.batched_nms(boxes[:0], scores[:0], classes[:0], 0.5).numel() == 0


def test_the_random_batch_is_seeded_and_the_reference_targets_pad_it():
    images, labels = br.random_batch(4, 64, seed=1)
    again, labels2 = br.random_batch(4, 64, seed=1)
    assert torch.equal(images, again) and all(torch.equal(a, b) for a, b in zip(labels, labels2))
    assert images.shape == (4, 3, 64, 64) and 0 <= images.min() and images.max() <= 255
    for t in labels:
        assert t.shape[1] == 6 and 1 <= len(t) <= 4
        cx, cy, w, h = t[:, 1], t[:, 2], t[:, 3], t[:, 4]
        assert (cx - w / 2 >= 0).all() and (cx + w / 2 <= 64).all() and (cy + h / 2 <= 64).all()
        assert ((t[:, 0] >= 0) & (t[:, 0] < br.NUM_CLASSES)).all()
    targets = br.reference_targets(labels)
    assert targets.shape == (4, 120, 5)
    for b, t in enumerate(labels):
        assert torch.equal(targets[b, :len(t)], t[:, :5]) and not targets[b, len(t):].any()
        assert int((targets[b].sum(1) > 0).sum()) == len(t)  # how the reference's head counts the boxes
    with pytest.raises(ValueError, match="image 0: 3 boxes"):
        br.reference_targets([torch.ones(3, 6)], max_labels=2)


def test_the_report_gives_each_layout_its_ratio_to_the_reference_and_its_verdict():
    r = {"parameters": {"reference": br.PARAMETERS, "ours": br.PARAMETERS},
         "bare": {"reference": 4.0, "ours": 4.0, "ours, channels_last": 4.4},
         "bare_halves": [{"reference": 4.0, "ours": 4.0}],
         "loop": {0: 3.6}, "loop_channels_last": {0: 5.0}}
    lines = br.report(r, None)
    assert any("channels_last:" in line and "1.10x the reference" in line and "1.10x ours in NCHW" in line
               for line in lines)
    nchw = next(line for line in lines if "loop, workers 0:" in line)
    nhwc = next(line for line in lines if "loop, workers 0, channels_last:" in line)
    assert "0.90x the reference's bare step, misses the 1.2x target" in nchw
    assert "1.25x the reference's bare step, meets the 1.2x target" in nhwc
    without = br.report({**r, "bare": {"reference": 4.0, "ours": 4.0}, "loop_channels_last": {}}, None)
    assert not any("channels_last" in line for line in without) and len(without) == len(lines) - 2
