"""Training: the loss falls on a tiny batch, exact resume, schedule, weight-decay groups, depth-loss plumbing,
initialisation from a 2D-only checkpoint."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from models.checkpoint import init_from_checkpoint, load_checkpoint
from models.data import AugmentConfig, iter_batches, list_source
from models.decode import make_anchors
from models.engine.train_config import TrainConfig
from models.engine.loop import FitOptions, ShardSteps, fit
from models.engine.schedule import learning_rate, param_groups
from models.yolox_loss import yolox_loss
from models.network.yolox import build_yolox
from tests.model_fixtures import RegressionCodec, blob_samples, one_torch_thread  # noqa: F401

SIZE = 64
QUIET = FitOptions(progress=False)
ONE_EPOCH_THEN_STOP = FitOptions(progress=False, stop_after_epochs=1)   # an interrupted run


def _cfg(**kw) -> TrainConfig:
    base = dict(input_size=SIZE, crop=None, epochs=2, batch=2, lr_per_image=0.01 / 4, warmup_epochs=0.5, no_aug_epochs=1,
                augment=AugmentConfig(hflip=0.5, translate=0.1, brightness=0.1, contrast=0.1), seed=3, workers=1)
    return TrainConfig(**{**base, **kw})


def test_loss_decreases_when_overfitting_a_tiny_batch():
    torch.manual_seed(0)
    model = build_yolox(1).train()
    batch = next(iter_batches(blob_samples(2, seed=1), 2, SIZE))
    anchors = make_anchors((SIZE, SIZE), model.strides)
    opt = torch.optim.SGD(model.parameters(), lr=0.005, momentum=0.9, nesterov=True)
    codec = RegressionCodec()
    losses = []
    for _ in range(20):
        out = yolox_loss(model(batch.images), batch.labels, anchors, 6, use_l1=True, codec=codec, w_de=1.0)
        opt.zero_grad()
        out["total"].backward()
        opt.step()
        losses.append(float(out["total"].detach()))
    # SimOTA re-assigns as the model changes, so single steps are noisy: compare the last three with the start
    assert sum(losses[-3:]) / 3 < 0.65 * losses[0], losses


def test_depth_loss_only_on_objects_with_a_range():
    torch.manual_seed(0)
    model = build_yolox(1).train()
    anchors = make_anchors((SIZE, SIZE), model.strides)
    no_range = next(iter_batches(blob_samples(2, ranges=(None,)), 2, SIZE))
    raw = model(no_range.images)
    out = yolox_loss(raw, no_range.labels, anchors, 6, codec=RegressionCodec(), w_de=1.0)
    assert out["num_fg"] > 0 and float(out["de"].detach()) == 0.0
    out["total"].backward()
    assert model.head.depth_pred.weight.grad is not None and model.head.depth_pred.weight.grad.abs().sum() == 0
    with_range = next(iter_batches(blob_samples(2, ranges=(300.0,)), 2, SIZE))
    de = yolox_loss(model(with_range.images), with_range.labels, anchors, 6, codec=RegressionCodec(), w_de=1.0)["de"]
    assert float(de.detach()) > 0


def test_image_without_objects_trains_objectness_only():
    model = build_yolox().train()
    anchors = make_anchors((SIZE, SIZE), model.strides)
    batch = next(iter_batches(blob_samples(1, objects=0), 1, SIZE))
    out = yolox_loss(model(batch.images), batch.labels, anchors, 6)
    assert out["num_fg"] == 0 and float(out["iou"].detach()) == 0 and float(out["obj"].detach()) > 0


def test_checkpoint_resumes_to_identical_weights(tmp_path):
    samples = blob_samples(4, seed=2)
    cfg = _cfg()
    torch.manual_seed(0)
    straight = build_yolox()
    fit(straight, ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path / "a", QUIET)

    torch.manual_seed(0)
    interrupted = build_yolox()
    fit(interrupted, ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path / "b", ONE_EPOCH_THEN_STOP)
    assert load_checkpoint(tmp_path / "b" / "last.pt")["epoch"] == 1
    torch.manual_seed(123)  # a new process: different RNG state, fresh model
    resumed = build_yolox()
    summary = fit(resumed, ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path / "b", QUIET)
    assert summary["epochs_done"] == 2

    a, b = load_checkpoint(tmp_path / "a" / "last.pt"), load_checkpoint(tmp_path / "b" / "last.pt")
    for part in ("model", "ema"):
        assert a[part].keys() == b[part].keys()
        for k in a[part]:
            assert torch.equal(a[part][k], b[part][k]), (part, k)
    assert a["history"] == b["history"]


def _scored_by_inference(samples):
    """A validator that runs real inference (eval mode, no grad) on ``samples`` and reports a number of it."""
    from models.predict import PredictConfig, predict_samples

    def validate(model):
        rows = list(predict_samples(model, samples, PredictConfig(input_size=SIZE, batch=2), progress=False))
        return {"map": float(len(rows)), "fitness": None}
    return validate


def test_validation_and_curves_change_no_weight_and_survive_a_resume(tmp_path):
    samples = blob_samples(4, seed=2)
    cfg = _cfg(val_every=1)
    torch.manual_seed(0)
    plain = build_yolox()
    fit(plain, ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path / "plain", QUIET)

    torch.manual_seed(0)
    validated = build_yolox()
    fit(validated, ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path / "a",
        FitOptions(progress=False, validate=_scored_by_inference(samples), curves_dir=tmp_path / "curves_a"))
    torch.manual_seed(0)
    validated_b = FitOptions(progress=False, validate=_scored_by_inference(samples), curves_dir=tmp_path / "curves_b")
    fit(build_yolox(), ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path / "b", replace(validated_b, stop_after_epochs=1))
    fit(build_yolox(), ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path / "b", validated_b)

    a, p = load_checkpoint(tmp_path / "a" / "last.pt"), load_checkpoint(tmp_path / "plain" / "last.pt")
    for part in ("model", "ema"):
        for k in a[part]:
            assert torch.equal(a[part][k], p[part][k]), (part, k)
    assert [h["val"] for h in a["history"]] and all("val" not in h for h in p["history"])
    assert all(h["lr"] > 0 for h in a["history"])
    files = sorted(f.relative_to(tmp_path / "curves_a") for f in (tmp_path / "curves_a").rglob("*") if f.is_file())
    assert Path("plots/metrics/val/map.tsv") in files and Path("plots/metrics/val/fitness.tsv") not in files
    for f in files:   # a resumed run's curves are byte for byte the uninterrupted run's
        assert (tmp_path / "curves_a" / f).read_bytes() == (tmp_path / "curves_b" / f).read_bytes(), f


def test_validation_runs_every_nth_epoch_and_after_the_last():
    from models.engine.loop import _validates

    cfg = _cfg(epochs=5, val_every=2)
    assert [e for e in range(1, 6) if _validates(e, cfg)] == [2, 4, 5]
    with pytest.raises(Exception, match="val_every"):
        TrainConfig.from_params({"val_every": 0})


def test_a_different_config_starts_over(tmp_path):
    samples = blob_samples(2)
    torch.manual_seed(0)
    fit(build_yolox(), ShardSteps(list_source(samples, 0)), _cfg(epochs=2), tmp_path, ONE_EPOCH_THEN_STOP)
    summary = fit(build_yolox(), ShardSteps(list_source(samples, 0)), _cfg(epochs=2, batch=1), tmp_path, ONE_EPOCH_THEN_STOP)
    assert [h["epoch"] for h in summary["history"]] == [1]


def test_learning_rate_schedule():
    cfg = _cfg(epochs=10, batch=64, lr_per_image=0.01 / 64, warmup_epochs=2, no_aug_epochs=2, min_lr_ratio=0.05)
    ipe = 100
    assert learning_rate(0, ipe, cfg) == 0.0
    assert learning_rate(100, ipe, cfg) == pytest.approx(0.01 * 0.25)      # quadratic warm-up
    assert learning_rate(200, ipe, cfg) == pytest.approx(0.01)             # peak at the end of warm-up
    assert learning_rate(500, ipe, cfg) == pytest.approx(0.0005 + 0.5 * 0.0095 * (1 + math.cos(math.pi * 0.5)))
    assert learning_rate(800, ipe, cfg) == pytest.approx(0.0005)           # final no-aug epochs: min lr
    assert learning_rate(999, ipe, cfg) == pytest.approx(0.0005)


def test_no_weight_decay_on_batchnorm_and_biases():
    model = build_yolox()
    no_decay, decay = param_groups(model, 5e-4)
    assert decay["weight_decay"] == 5e-4 and no_decay["weight_decay"] == 0.0
    ids = {id(p) for p in decay["params"]}
    assert id(model.head.cls_preds[0].weight) in ids
    assert id(model.head.cls_preds[0].bias) not in ids
    assert id(model.backbone.backbone.stem.conv.bn.weight) not in ids
    assert len(no_decay["params"]) + len(decay["params"]) == len(list(model.parameters()))


def test_depth_model_initialised_from_a_2d_checkpoint(tmp_path):
    torch.manual_seed(0)
    fit(build_yolox(), ShardSteps(list_source(blob_samples(2), 0)), _cfg(epochs=1), tmp_path, QUIET)
    depth_model = build_yolox(8)
    report = init_from_checkpoint(depth_model, tmp_path / "last.pt")
    assert report["left_at_init"] and all(n.startswith("head.depth_") for n in report["left_at_init"])
    ema = load_checkpoint(tmp_path / "last.pt")["ema"]
    assert torch.equal(depth_model.state_dict()["head.cls_preds.0.weight"], ema["head.cls_preds.0.weight"])


def test_train_config_from_params():
    cfg = TrainConfig.from_params({"input_size": 320, "epochs": 4, "batch": 8, "warmup_epochs": 1,
                                   "augment": {"hflip": 0.5, "translate": 0.1}})
    assert cfg.epochs == 4 and cfg.augment.hflip == 0.5 and cfg.augment.translate == 0.1
    with pytest.raises(ValueError, match="multiple of 32"):
        TrainConfig.from_params({"input_size": 300})
    # strict: an integer field never truncates, unknown keys are named with their section
    with pytest.raises(ValueError, match=r"train\.no_aug_epochs: expected int, got 1\.5"):
        TrainConfig.from_params({"no_aug_epochs": 1.5})
    with pytest.raises(ValueError, match=r"train: unknown key\(s\) \['epoch'\]"):
        TrainConfig.from_params({"epoch": 3})
    with pytest.raises(ValueError, match=r"train\.augment: unknown key\(s\) \['scale'\]"):
        TrainConfig.from_params({"augment": {"scale": 0.5}})
    with pytest.raises(ValueError, match="resize must be one of"):
        TrainConfig.from_params({"resize": "crop"})


def test_code_defaults_equal_params_yaml():
    from dataclasses import asdict

    from pipeline.core.params import project_section

    section = project_section("train")
    assert asdict(TrainConfig.from_params(section)) == asdict(TrainConfig())
    # every train setting is written out in params.yaml, but the seed: the stages take it from params ``seeds``
    assert set(section) == set(asdict(TrainConfig())) - {"seed"}, "every train setting is written out in params.yaml"


def test_coco_weights_load_everything_but_the_class_layers(tmp_path):
    from models.checkpoint import load_coco_weights

    torch.manual_seed(1)
    coco = build_yolox(num_classes=80)   # the official file's layout: {"model": state_dict} with 80 classes
    torch.save({"model": coco.state_dict(), "start_epoch": 300}, tmp_path / "yolox_tiny.pth")
    torch.manual_seed(2)
    model = build_yolox()
    report = load_coco_weights(model, tmp_path / "yolox_tiny.pth")
    assert report["skipped"] == [f"head.cls_preds.{i}.{p}" for i in range(3) for p in ("bias", "weight")]
    assert report["loaded"] == report["total"] - 6
    assert torch.equal(model.state_dict()["backbone.backbone.stem.conv.conv.weight"],
                       coco.state_dict()["backbone.backbone.stem.conv.conv.weight"])
    assert torch.allclose(model.head.cls_preds[0].bias, torch.full((6,), -4.59512), atol=1e-4)  # prior re-set


def test_depth_head_fine_tune_leaves_the_detector_untouched(tmp_path):
    torch.manual_seed(0)
    model = build_yolox(1)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    fit(model, ShardSteps(list_source(blob_samples(4, seed=2), 0)), _cfg(epochs=1, no_aug_epochs=0, trainable="depth_head"),
        tmp_path, FitOptions(codec=RegressionCodec(), w_de=1.0, progress=False))
    after = model.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed, "the depth head did not learn"
    # weights and BN statistics of everything but the depth head are bit-identical
    assert all(k.startswith(("head.depth_convs.", "head.depth_pred.")) for k in changed), sorted(changed)[:5]
    assert any(k.startswith("head.depth_pred.") for k in changed)


def test_trainable_must_be_known_and_match_the_model(tmp_path):
    with pytest.raises(ValueError, match="trainable"):
        TrainConfig.from_params({"trainable": "backbone"})
    with pytest.raises(ValueError, match="no such parameters"):
        fit(build_yolox(0), ShardSteps(list_source(blob_samples(2), 0)), _cfg(epochs=1, trainable="depth_head"), tmp_path, QUIET)


def _weights_digest(model) -> str:
    import hashlib

    h = hashlib.sha256()
    for k, v in model.state_dict().items():
        h.update(k.encode())
        h.update(v.contiguous().numpy().tobytes())
    return h.hexdigest()


def _train_digest(tmp_path, name, *, workers, n=6, epochs=2, size=32, batch=2, channels_last=False,
                  crop=None) -> str:
    cfg = _cfg(input_size=size, epochs=epochs, batch=batch, workers=workers, channels_last=channels_last, crop=crop)
    torch.manual_seed(0)
    model = build_yolox()
    fit(model, ShardSteps(list_source(blob_samples(n, seed=9), cfg.seed)), cfg, tmp_path / name, QUIET)
    return _weights_digest(model)


def test_training_bytes_do_not_depend_on_the_number_of_workers(tmp_path):
    # augmentation is seeded per sample, never per worker: 0 (in process), 1 and 2 worker processes agree exactly
    digests = {w: _train_digest(tmp_path, f"w{w}", workers=w, n=4) for w in (0, 2)}
    assert digests[0] == digests[2]


def test_training_on_crops_is_seeded_per_sample_and_learns_from_the_windows(tmp_path):
    """train.crop: 32 px windows of the 64 px input; the window is drawn per sample (not per worker), and the
    loss over the windows falls as the network fits them."""
    digests = {w: _train_digest(tmp_path, f"c{w}", workers=w, n=4, size=64, crop=32) for w in (0, 2)}
    assert digests[0] == digests[2] != _train_digest(tmp_path, "whole", workers=0, n=4, size=64)
    # uniform windows (crop_small_power 0, the default): at 1 the windows favour the smallest blob and the loss
    # falls less in 30 epochs (10.4 -> 8.2)
    cfg = _cfg(input_size=64, crop=32, crop_small_power=0.0, epochs=30, batch=4, no_aug_epochs=0, warmup_epochs=0.0,
               workers=0, augment=AugmentConfig(hflip=0.0, translate=0.0, brightness=0.0, contrast=0.0))
    torch.manual_seed(0)
    summary = fit(build_yolox(), ShardSteps(list_source(blob_samples(4, seed=2), cfg.seed)), cfg, tmp_path / "fit", QUIET)
    losses = [h["total"] for h in summary["history"]]   # 10.4 -> 6.3 when written: a new window every epoch
    assert sum(losses[-3:]) / 3 < 0.75 * sum(losses[:3]) / 3, losses
    with pytest.raises(ValueError, match="crop must be null or a positive multiple of 32 up to input_size"):
        TrainConfig.from_params({"input_size": 64, "crop": 96})
    with pytest.raises(ValueError, match="crop_small_power must be >= 0"):
        TrainConfig.from_params({"crop_small_power": -0.5})


@pytest.mark.slow  # 2 x 200 steps per layout: about a minute or two each on 2 shared cores
@pytest.mark.parametrize("channels_last", [False, True], ids=["nchw", "channels_last"])
def test_a_few_hundred_steps_are_bit_identical_run_to_run(tmp_path, channels_last):
    torch.use_deterministic_algorithms(True)
    try:
        # 40 frames, batch 2, 10 epochs = 200 steps at 32 px (one torch thread: the fixture)
        a = _train_digest(tmp_path, "a", workers=0, n=40, epochs=10, batch=2, channels_last=channels_last)
        b = _train_digest(tmp_path, "b", workers=2, n=40, epochs=10, batch=2, channels_last=channels_last)
    finally:
        torch.use_deterministic_algorithms(False)
    assert a == b


def test_bf16_autocast_on_cpu_trains_with_finite_losses_and_fp32_loss(tmp_path):
    cfg = _cfg(input_size=32, epochs=1, no_aug_epochs=0, warmup_epochs=0.0, precision="bf16", channels_last=True)
    torch.manual_seed(0)
    model = build_yolox(1)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    summary = fit(model, ShardSteps(list_source(blob_samples(4, seed=1), 0)), cfg, tmp_path,
                  FitOptions(codec=RegressionCodec(), w_de=1.0, progress=False))
    assert all(math.isfinite(h[k]) for h in summary["history"] for k in ("total", "iou", "obj", "cls", "de"))
    assert any(not torch.equal(before[k], v) for k, v in model.state_dict().items())
    assert all(v.dtype == before[k].dtype for k, v in model.state_dict().items())  # weights stay fp32


def test_auto_precision_is_what_the_device_runs_natively_and_the_run_records_it(tmp_path, monkeypatch):
    from models import device as dev

    flags = tmp_path / "cpuinfo"
    flags.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512bw\n")
    assert not dev.cpu_has_native_bf16(str(flags))
    flags.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512_bf16\n")
    assert dev.cpu_has_native_bf16(str(flags))
    assert not dev.cpu_has_native_bf16(str(tmp_path / "absent"))
    assert dev.check_precision("auto", torch.device("cuda")) == "fp16"
    for native, expected in ((True, "bf16"), (False, "fp32")):
        monkeypatch.setattr(dev, "cpu_has_native_bf16", lambda native=native: native)
        assert dev.check_precision("auto", torch.device("cpu")) == expected
        torch.manual_seed(0)
        out = tmp_path / expected
        summary = fit(build_yolox(), ShardSteps(list_source(blob_samples(2, seed=4), 0)),
                      _cfg(precision="auto", device="cpu"), out, QUIET)
        assert summary["precision"] == expected
        # the identity holds the precision as it ran: a bf16 checkpoint never resumes as fp32 elsewhere
        assert load_checkpoint(out / "last.pt")["fingerprint"]["train"]["precision"] == expected


def test_fp16_needs_cuda_and_checkpoints_resume_across_device_settings(tmp_path, monkeypatch):
    from models.device import DeviceError

    with pytest.raises(DeviceError, match="fp16 needs a CUDA device"):
        fit(build_yolox(), ShardSteps(list_source(blob_samples(2), 0)), _cfg(precision="fp16", device="cpu"), tmp_path, QUIET)
    # a checkpoint is read onto the CPU whatever device wrote it (map_location), and the fingerprint ignores the
    # device: training started on one device resumes on another
    samples = blob_samples(2, seed=4)
    torch.manual_seed(0)
    fit(build_yolox(), ShardSteps(list_source(samples, 0)), _cfg(device="cpu"), tmp_path / "x", ONE_EPOCH_THEN_STOP)
    ckpt = load_checkpoint(tmp_path / "x" / "last.pt")
    assert all(v.device.type == "cpu" for v in ckpt["model"].values())
    torch.manual_seed(0)
    summary = fit(build_yolox(), ShardSteps(list_source(samples, 0)), _cfg(device="auto"), tmp_path / "x", QUIET)
    assert [h["epoch"] for h in summary["history"]] == [1, 2]


def test_a_fresh_bin_head_starts_exactly_uniform_and_a_regression_head_at_its_prior():
    from models.depth.codec import build_codec
    from models.train import init_depth_head

    features = 5.0 * torch.randn(1, 3, SIZE, SIZE)   # large inputs: outliers must not make the start peaked
    for spec in ({"head": "classification", "encoding": "bins", "loss": "sa_sl1"},
                 {"head": "classification", "encoding": "bins", "loss": "ce"}):
        codec = build_codec(spec)
        torch.manual_seed(0)
        model = build_yolox(depth_outputs=codec.num_outputs).eval()
        init_depth_head(model, codec)
        raw = model(features)[..., -codec.num_outputs:].reshape(-1, codec.num_outputs)
        _, probs = codec.decode(raw)
        assert torch.allclose(probs, torch.full_like(probs, 1 / codec.num_outputs)), spec
    codec = build_codec({"head": "regression", "encoding": "direct", "loss": "sl1"})
    torch.manual_seed(0)
    model = build_yolox(depth_outputs=1)
    before = model.head.depth_pred.weight.clone()
    init_depth_head(model, codec)
    assert torch.equal(model.head.depth_pred.weight, before)   # regression weights untouched (gain 1)
    assert torch.equal(model.head.depth_pred.bias, codec.initial_bias().expand_as(model.head.depth_pred.bias))


def test_curves_are_written_in_a_git_repository_without_commits(tmp_path, monkeypatch):
    import json
    import subprocess

    from models.engine.dvclive_log import write_curves

    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)   # a fresh `git init`: no commit yet
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DVC_ROOT", str(tmp_path))   # as inside `dvc repro`
    write_curves("curves", [{"epoch": 1, "total": 2.0, "lr": 0.1, "val": {"map": 0.5}}])
    assert json.loads(Path("curves/metrics.json").read_text()) == {
        "train": {"loss": {"total": 2.0}, "lr": 0.1}, "val": {"map": 0.5}, "step": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == [".git", "curves"]   # nothing else written


def test_the_multi_tensor_sgd_step_gives_the_single_tensor_loops_weights_bit_for_bit():
    # models.engine.state builds SGD with foreach=True for speed; it must not change one bit of the arithmetic
    from models.engine.schedule import param_groups

    def trained(foreach: bool) -> dict[str, torch.Tensor]:
        torch.manual_seed(0)
        model = build_yolox().to(memory_format=torch.channels_last).train()
        opt = torch.optim.SGD(param_groups(model, 5e-4), lr=1e-2, momentum=0.9, nesterov=True, foreach=foreach)
        g = torch.Generator().manual_seed(1)
        anchors = make_anchors((64, 64), model.strides)
        labels = [torch.tensor([[0, 30.0, 30.0, 12.0, 8.0, 300.0]]) for _ in range(2)]
        for _ in range(3):
            x = (torch.rand(2, 3, 64, 64, generator=g) * 255).contiguous(memory_format=torch.channels_last)
            loss = yolox_loss(model(x).float(), labels, anchors, 6)["total"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        return {**model.state_dict(), **{f"m{i}": s["momentum_buffer"] for i, s in enumerate(opt.state.values())}}

    single, multi = trained(False), trained(True)
    assert single.keys() == multi.keys() and all(torch.equal(single[k], multi[k]) for k in single)


def test_an_unfinished_checkpoint_resumes_only_under_the_code_that_wrote_it(tmp_path, capsys):
    samples, cfg = blob_samples(4, seed=2), _cfg()
    stop = replace(ONE_EPOCH_THEN_STOP, code="code-a")
    fit(build_yolox(), ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path, stop)
    assert load_checkpoint(tmp_path / "last.pt")["fingerprint"]["code"] == "code-a"
    capsys.readouterr()
    # other code: the unfinished epochs are not resumed
    summary = fit(build_yolox(), ShardSteps(list_source(samples, cfg.seed)), cfg, tmp_path,
                  replace(QUIET, code="code-b"))
    assert "code" in capsys.readouterr().out.split("not resuming", 1)[1].split("\n")[0]
    assert summary["epochs_done"] == 2
    # a finished checkpoint leaves the code out: an edit that changes no number changes no byte of it
    assert "code" not in load_checkpoint(tmp_path / "last.pt")["fingerprint"]
