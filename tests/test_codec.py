"""The depth codec the detector calls: build_codec over the params.yaml registry, shapes, errors, and learning."""

import math

import pytest
import torch

from models.depth import build_codec, classification
from pipeline.core.errors import AOTFormatError
from pipeline.core.params import load_params

DEPTH_VARIANTS = {
    "direct_sl1": ("regression", 1), "direct_mse": ("regression", 1), "direct_berhu": ("regression", 1),
    "inverse_sl1": ("regression", 1), "inverse_mse": ("regression", 1),
    "log_sl1": ("regression", 1), "log_mse": ("regression", 1),
    "sigmoid_sl1": ("regression", 1), "sigmoid_mse": ("regression", 1),
    "relu_sl1": ("regression", 1), "relu_mse": ("regression", 1),
    "cls_ce": ("classification", 8), "cls_sa_sl1": ("classification", 8), "cls_sa_mse": ("classification", 8),
    "ordinal": ("ordinal", 14),
}
TARGETS_M = torch.linspace(10.0, 699.0, 64)


@pytest.fixture(scope="module")
def registry():
    return load_params("params.yaml")["variants"]


def test_2d_only_has_no_codec(registry):
    assert registry["2d_only"].get("depth") is None
    assert build_codec(None) is None


@pytest.mark.parametrize("name", sorted(DEPTH_VARIANTS))
def test_registry_variant_builds(registry, name):
    kind, outputs = DEPTH_VARIANTS[name]
    variant = registry[name]
    codec = build_codec(variant["depth"], source=f"params.yaml: variants.{name}")
    assert (codec.kind, codec.num_outputs) == (kind, outputs)
    assert variant["w_de"] > 0
    assert variant["init"] == "results/checkpoints/2d_only/seed{seed}/last.pt"


@pytest.mark.parametrize("name", sorted(DEPTH_VARIANTS))
def test_weighted_loss_decreases_under_sgd(registry, name):
    # A toy model: raw = [1, d/700] @ W, W = 0. Plain SGD on w_de * L_DE must lower the loss step after step.
    codec = build_codec(registry[name]["depth"])
    w_de = registry[name]["w_de"]
    features = torch.stack([torch.ones_like(TARGETS_M), TARGETS_M / 700.0], dim=1)
    weights = torch.zeros(2, codec.num_outputs, requires_grad=True)
    opt = torch.optim.SGD([weights], lr=0.02)
    history = []
    for _ in range(12):
        loss = w_de * codec.loss(features @ weights, TARGETS_M)
        assert torch.isfinite(loss)
        opt.zero_grad()
        loss.backward()
        opt.step()
        history.append(loss.item())
    assert all(b <= a for a, b in zip(history, history[1:])), history
    assert history[-1] < history[0]


@pytest.mark.parametrize("name", sorted(DEPTH_VARIANTS))
def test_empty_batch_and_decode_shapes(registry, name):
    codec = build_codec(registry[name]["depth"])
    raw = torch.zeros(0, codec.num_outputs, requires_grad=True)
    loss = codec.loss(raw, torch.zeros(0))
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()

    depth, probs = codec.decode(torch.randn(5, codec.num_outputs))
    assert depth.shape == (5,) and torch.isfinite(depth).all()
    if codec.kind == "regression":
        assert probs is None
    else:
        assert probs.shape == (5, 8)
        torch.testing.assert_close(probs.sum(dim=1), torch.ones(5))


@pytest.mark.parametrize(
    "spec, bias",
    [
        ({"head": "regression", "encoding": "direct", "loss": "sl1"}, 350.0),
        ({"head": "regression", "encoding": "inverse", "loss": "sl1"}, 1 / 350),
        ({"head": "regression", "encoding": "log", "loss": "mse"}, math.log(350.0)),
        ({"head": "regression", "encoding": "sigmoid", "loss": "sl1"}, 0.0),
        ({"head": "regression", "encoding": "relu", "loss": "mse"}, 0.0),
    ],
)
def test_initial_bias_decodes_to_the_prior(spec, bias):
    codec = build_codec(spec)
    assert codec.initial_bias().item() == pytest.approx(bias, rel=1e-6, abs=1e-7)
    assert codec.decode(codec.initial_bias()[None, :])[0].item() == pytest.approx(350.0, rel=1e-5)


def test_initial_bias_of_bin_heads_is_zero():
    assert build_codec({"head": "classification", "loss": "ce"}).initial_bias().tolist() == [0.0] * 8
    assert build_codec({"head": "ordinal"}).initial_bias().tolist() == [0.0] * 14


def test_loss_values_through_the_codec():
    sig = build_codec({"head": "regression", "encoding": "sigmoid", "loss": "mse"})
    # output 0 decodes to 350 m; target 175 m encodes to logit(0.25) = -ln 3
    assert sig.loss(torch.zeros(1, 1), torch.tensor([175.0])).item() == pytest.approx(math.log(3) ** 2, rel=1e-6)
    ce = build_codec({"head": "classification", "loss": "ce"})
    assert ce.loss(torch.zeros(2, 8), torch.tensor([5.0, 900.0])).item() == pytest.approx(math.log(8))
    sa = build_codec({"head": "classification", "loss": "sa_mse", "beta": 3})
    assert sa.loss(torch.zeros(1, 8), torch.tensor([50.0])).item() == pytest.approx(3.5**2)
    assert build_codec({"head": "ordinal"}).loss(torch.zeros(1, 14), torch.tensor([700.0])).item() == \
        pytest.approx(7 * math.log(2))


def test_defaults_are_filled_into_the_spec():
    spec = build_codec({"head": "regression", "encoding": "sigmoid", "loss": "sl1"}).spec
    assert spec == {"head": "regression", "encoding": "sigmoid", "loss": "sl1", "d_min": 0.0, "d_max": 700.0,
                    "eps": 1e-3}
    assert build_codec({"head": "classification", "loss": "sa_sl1"}).spec["beta"] == 3.0
    assert build_codec({"head": "regression", "encoding": "direct", "loss": "berhu"}).spec["c_fraction"] == 0.2


def test_half_precision_outputs_give_a_float32_loss():
    codec = build_codec({"head": "regression", "encoding": "direct", "loss": "mse"})
    loss = codec.loss(torch.zeros(2, 1, dtype=torch.float16), torch.tensor([600.0, 700.0]))
    assert loss.dtype == torch.float32 and loss.item() == pytest.approx((600**2 + 700**2) / 2)


@pytest.mark.parametrize(
    "spec, words",
    [
        ({"head": "mlp"}, "head 'mlp'"),
        ({"head": "regression", "encoding": "sqrt", "loss": "sl1"}, "encoding 'sqrt'"),
        ({"head": "regression", "encoding": "direct", "loss": "ce"}, "loss 'ce'"),
        ({"head": "regression", "encoding": "direct", "loss": "sl1", "d_max": 700}, "unknown key"),
        ({"head": "regression", "encoding": "sigmoid", "loss": "sl1", "d_max": -1}, "d_max > d_min"),
        ({"head": "regression", "encoding": "direct", "loss": "berhu", "c_fraction": 0}, "c_fraction"),
        ({"head": "classification", "loss": "ce", "beta": 3}, "unknown key"),
        ({"head": "classification", "loss": "sa_sl1", "betta": 3}, "unknown key"),
        ({"head": "classification", "loss": "sa_sl1", "beta": 0}, "beta"),
        ({"head": "classification", "encoding": "log", "loss": "ce"}, "encoding 'bins'"),
        ({"head": "ordinal", "loss": "ce"}, "loss 'ordinal'"),
        (["regression"], "mapping"),
    ],
)
def test_bad_specs_are_clear_errors(spec, words):
    with pytest.raises(AOTFormatError, match=words) as err:
        build_codec(spec, source="params.yaml: variants.x")
    assert str(err.value).startswith("params.yaml: variants.x: depth: ")


def test_bad_inputs():
    codec = build_codec({"head": "classification", "loss": "ce"})
    with pytest.raises(ValueError, match=r"\[N, 8\]"):
        codec.loss(torch.zeros(3, 1), torch.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        codec.loss(torch.zeros(2, 8), torch.tensor([1.0, float("nan")]))
    with pytest.raises(ValueError, match="target_m"):
        codec.loss(torch.zeros(2, 8), torch.zeros(3))


def test_initial_weight_gain_zero_only_for_classification():
    assert build_codec({"head": "classification", "loss": "ce"}).initial_weight_gain() == 0.0
    assert build_codec({"head": "classification", "loss": "sa_sl1", "beta": 3}).initial_weight_gain() == 0.0
    assert build_codec({"head": "ordinal"}).initial_weight_gain() == 1.0
    assert build_codec({"head": "regression", "encoding": "sigmoid", "loss": "sl1"}).initial_weight_gain() == 1.0


def test_soft_argmax_head_starts_uniform_and_learns_on_outlier_features():
    # A trained detector's foreground features are outliers (rms ~3 here); with the default init of the last conv,
    # softmax(3 * raw) is nearly one-hot and the Soft-Argmax gradient all but vanishes. The gain fixes the start.
    codec = build_codec({"head": "classification", "loss": "sa_sl1", "beta": 3})
    torch.manual_seed(0)
    feats = 3.0 * torch.randn(64, 96)
    target_m = torch.full((64,), 650.0)                     # bin 6, far from the uniform start's index 3.5

    def start(gain: float) -> tuple[torch.Tensor, float]:
        torch.manual_seed(1)
        head = torch.nn.Linear(96, 8)
        with torch.no_grad():
            head.bias.copy_(codec.initial_bias())
            head.weight.mul_(gain)
        raw = head(feats)
        p = torch.softmax(3.0 * raw.detach(), dim=1)
        codec.loss(raw, target_m).backward()
        return p, float(head.bias.grad.abs().sum())

    p_default, grad_default = start(1.0)
    p_fixed, grad_fixed = start(codec.initial_weight_gain())
    entropy = lambda p: float(-(p * p.log()).sum(1).mean())  # noqa: E731
    assert entropy(p_default) < 0.5 * math.log(8)            # the defect: peaked before the first step
    assert entropy(p_fixed) == pytest.approx(math.log(8), rel=1e-6)
    assert classification.soft_argmax(torch.zeros(1, 8)).item() == pytest.approx(3.5)
    assert grad_fixed > 3.0 * grad_default
