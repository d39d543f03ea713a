"""YOLOX-Tiny: the paper's exact parameter counts, output shapes per level, FLOPs, model-info."""

from __future__ import annotations

import json

import pytest
import torch

from models.network.blocks import Focus
from models.network.yolox import build_yolox, count_parameters

from tests.model_fixtures import one_torch_thread  # noqa: F401 (autouse fixture)


@pytest.mark.parametrize("depth_outputs, expected", [
    (0, 5_034_321),    # 2D only, 6 classes
    (1, 5_200_690),    # regression
    (8, 5_201_369),    # classification: 7 bins + overflow
    (14, 5_201_951),   # ordinal: 7 interleaved pairs
])
def test_parameter_counts_match_the_paper(depth_outputs, expected):
    assert count_parameters(build_yolox(depth_outputs)) == expected


@pytest.mark.parametrize("depth_outputs", [0, 8])
def test_output_shapes_per_level(depth_outputs):
    model = build_yolox(depth_outputs).eval()
    x = torch.zeros(2, 3, 96, 128)
    with torch.no_grad():
        levels = model.forward_levels(x)
        flat = model(x)
    channels = 4 + 1 + 6 + depth_outputs
    assert [tuple(t.shape) for t in levels] == [(2, channels, 12, 16), (2, channels, 6, 8), (2, channels, 3, 4)]
    assert flat.shape == (2, 12 * 16 + 6 * 8 + 3 * 4, channels)
    # Flattening order: all stride-8 anchors (row-major), then stride 16, then stride 32.
    assert torch.equal(flat[:, :192], levels[0].flatten(2).permute(0, 2, 1))
    assert torch.equal(flat[:, 192 + 48:], levels[2].flatten(2).permute(0, 2, 1))


def test_depth_head_is_shared_across_levels():
    model = build_yolox(1)
    depth = {n: p.numel() for n, p in model.named_parameters() if "depth" in n}
    # one head for all three levels: two 3x3 conv-BN-SiLU 96 -> 96, then a 1x1 conv to the depth outputs
    assert sum(depth.values()) == 2 * (96 * 96 * 9 + 2 * 96) + 96 + 1
    assert all(n.startswith(("head.depth_convs.", "head.depth_pred.")) for n in depth)
    assert model.head.depth_pred.weight.shape == (1, 96, 1, 1)


def test_initial_objectness_and_class_prior():
    model = build_yolox().eval()
    with torch.no_grad():
        out = model(torch.zeros(1, 3, 64, 64))
    # biases start at the 1 % prior; the weights' contribution on a blank image is small
    assert out[0, :, 4].sigmoid().mean().item() == pytest.approx(0.01, abs=0.01)


def test_focus_space_to_depth_order():
    focus = Focus(1, 4)
    x = torch.arange(16.0).reshape(1, 1, 4, 4)
    captured = {}
    focus.conv.register_forward_pre_hook(lambda m, a: captured.setdefault("x", a[0]))
    focus(x)
    # channels: top-left, bottom-left, top-right, bottom-right (the official weights' order)
    assert captured["x"][0, :, 0, 0].tolist() == [0.0, 4.0, 1.0, 5.0]


def test_gflops_at_416_match_paper_md():
    from models.info import count_gflops

    assert count_gflops(build_yolox(0), 416) == pytest.approx(6.36, abs=0.01)
    head = count_gflops(build_yolox(1), 416) - count_gflops(build_yolox(0), 416)
    assert head == pytest.approx(1.18, abs=0.01)


def test_model_info_cli(tmp_path, capsys):
    from models.cli import run_aotdepth as main

    params = tmp_path / "params.yaml"
    params.write_text("train: {input_size: 64}\nvariants:\n  2d_only: {depth: null, w_de: 0.0, init: null}\n")
    assert main(["model-info", "--variant", "2d_only", "--json", "--params", str(params)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["parameters"] == 5_034_321 and info["input_size"] == 64
    assert "multiply-add = 2 FLOPs" in info["gflops_convention"] and info["gflops"] > 0
    assert main(["model-info", "--variant", "nope", "--params", str(params)]) == 2


def test_spp_pools_as_repeated_small_pools_give_exactly_the_parallel_pools():
    from torch import nn

    from models.network.blocks import SPPBottleneck

    spp = SPPBottleneck(8, 8).eval()
    assert spp.cascade and not SPPBottleneck(8, 8, (3, 7)).cascade
    x = torch.randn(2, 4, 11, 13)
    x[..., :5, :] = 0.25  # a flat region (letterbox padding): ties everywhere
    parallel = [nn.functional.max_pool2d(x, k, 1, k // 2) for k in (5, 9, 13)]
    pooled = [x]
    for _ in range(3):
        pooled.append(spp.m[0](pooled[-1]))
    for a, b in zip(parallel, pooled[1:]):
        assert torch.equal(a, b)
    with torch.no_grad():
        spp.cascade = False
        reference = spp(torch.randn(1, 8, 9, 9, generator=torch.Generator().manual_seed(1)))
        spp.cascade = True
        assert torch.equal(spp(torch.randn(1, 8, 9, 9, generator=torch.Generator().manual_seed(1))), reference)


def test_fused_model_computes_the_same_outputs_without_batchnorm():
    from torch import nn

    from models.network.fuse import fuse_model

    torch.manual_seed(0)
    model = build_yolox(8).eval()
    for bn in (m for m in model.modules() if isinstance(m, nn.BatchNorm2d)):  # trained-like statistics
        bn.running_mean.uniform_(-0.5, 0.5)
        bn.running_var.uniform_(0.5, 2.0)
        bn.weight.data.uniform_(0.5, 1.5)
        bn.bias.data.uniform_(-0.2, 0.2)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    fused = fuse_model(model)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in fused.modules())
    assert not fused.training and not any(p.requires_grad for p in fused.parameters())
    x = torch.rand(2, 3, 64, 64) * 255
    with torch.no_grad():
        expected, got = model(x), fused(x)
    assert torch.allclose(got, expected, rtol=1e-4, atol=1e-4)
    assert all(torch.equal(v, before[k]) for k, v in model.state_dict().items())  # the original is untouched


@pytest.mark.parametrize("depthwise", [False, True])
@pytest.mark.parametrize("channels_last", [False, True])
def test_depth_at_the_kept_anchors_is_the_full_maps_depth(depthwise, channels_last):
    """YOLOXHead.depth_at on each anchor's window gives forward's depth channels at every anchor of every level,
    the map's borders (zero padding) included; a forward without depth keeps the 2D channels as they are."""
    from torch import nn

    from models.network.yolox import YOLOX, NetworkConfig
    from models.predict import captured_stems, inference_model

    torch.manual_seed(0)
    model = YOLOX(NetworkConfig(depth_outputs=3, depthwise=depthwise)).eval()
    for bn in (m for m in model.modules() if isinstance(m, nn.BatchNorm2d)):
        bn.running_mean.uniform_(-0.5, 0.5)
        bn.running_var.uniform_(0.5, 2.0)
    fused = inference_model(model, channels_last=channels_last)
    x = torch.rand(2, 3, 96, 128) * 255           # 12 x 16, 6 x 8 and 3 x 4 cells
    with torch.no_grad(), captured_stems(fused) as stems:
        full = fused(x)
        without = fused(x, with_depth=False)
    assert without.shape[-1] == full.shape[-1] - 3 and torch.equal(without, full[..., :-3])
    n = full.shape[1]
    anchors = torch.stack(torch.meshgrid(torch.arange(2), torch.arange(n), indexing="ij"), -1).reshape(-1, 2)
    anchors = anchors[torch.randperm(len(anchors), generator=torch.Generator().manual_seed(1))]   # any order
    layouts = []   # each block's input: in the stems' layout, as the full maps run
    hook = fused.head.depth_convs[0].register_forward_pre_hook(lambda m, a: layouts.append(
        a[0].is_contiguous(memory_format=torch.channels_last) and not a[0].is_contiguous()))
    with torch.no_grad():
        got = fused.head.depth_at(stems, anchors)
    hook.remove()
    assert layouts == [channels_last] * len(stems)
    expected = full[anchors[:, 0], anchors[:, 1], -3:]
    assert expected.abs().max() > 0.01
    assert torch.allclose(got, expected, rtol=1e-5, atol=1e-6)
    assert fused.head.depth_at(stems, anchors[:0]).shape == (0, 3)


def test_with_depth_gives_each_detection_its_anchors_depth():
    """predict's order of work (2D forward, NMS, then the depth head at the kept anchors) keeps the rows the full
    forward's depth channels give."""
    from models.decode import make_anchors
    from models.predict import PredictConfig, captured_stems, inference_model, postprocess, with_depth

    torch.manual_seed(0)
    fused = inference_model(build_yolox(8))
    x = torch.rand(3, 3, 64, 64) * 255
    with torch.no_grad(), captured_stems(fused) as stems:
        full = fused(x)
        raw2d = fused(x, with_depth=False)
    cfg = PredictConfig(input_size=64, conf_threshold=0.0, max_detections=5)
    anchors = make_anchors((64, 64), fused.strides)
    expected = postprocess(full, anchors, 6, cfg)
    with torch.no_grad():
        got = with_depth(postprocess(raw2d, anchors, 6, cfg), fused.head, stems)
    for e, g in zip(expected, got, strict=True):
        assert len(g.anchors) == 5 and torch.equal(e.anchors, g.anchors) and torch.equal(e.boxes, g.boxes)
        assert g.depth_raw.shape == (5, 8) and torch.allclose(g.depth_raw, e.depth_raw, rtol=1e-5, atol=1e-6)
