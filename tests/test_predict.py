"""Inference: letterbox <-> frame pixels, decode + NMS on hand-made outputs, the predictions Parquet round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from models.data import AugmentConfig, letterbox, object_labels
from models.decode import cxcywh_to_xyxy, make_anchors, to_frame_pixels
from models.network.yolox import build_yolox
from models.predict import PredictConfig, postprocess, predict_samples
from pipeline.predictions import read_predictions, to_table, write_predictions
from tests.model_fixtures import RegressionCodec, blob_samples, one_torch_thread  # noqa: F401


@pytest.mark.parametrize("translate", [0.0, 0.2])
def test_letterbox_and_back_to_frame_pixels(translate):
    sample = blob_samples(1, h=432, w=512, seed=4)[0]
    labels = object_labels(sample.meta)
    aug = AugmentConfig(hflip=0.0, translate=translate, brightness=0.0, contrast=0.0)
    lb = letterbox(sample.image, labels, 320, aug=aug, rng=np.random.default_rng(0))
    assert lb.image.shape == (320, 320) and lb.ratio == pytest.approx((320 / 512, 320 / 512))
    ox, oy = (int(v) for v in lb.offset)
    assert (ox, oy) == (0, 0) if translate == 0 else (ox, oy) != (0, 0)
    # the 320 x 270 frame sits at the offset; everything else is the grey pad
    pasted = np.zeros((320, 320), bool)
    pasted[max(oy, 0):min(oy + 270, 320), max(ox, 0):min(ox + 320, 320)] = True
    assert (lb.image[~pasted] == 114).all() and (lb.image[pasted] != 114).any()
    back = to_frame_pixels(cxcywh_to_xyxy(torch.from_numpy(lb.labels[:, 1:5]).double()), lb.ratio, lb.offset,
                           lb.frame_wh)
    want = torch.tensor([[o["x"], o["y"], o["x"] + o["w"], o["y"] + o["h"]] for o in sample.meta["objects"]],
                        dtype=torch.float64)
    assert len(back) == len(want) and torch.allclose(back, want, atol=1e-4)
    assert np.array_equal(lb.labels[:, 5], labels[:, 5], equal_nan=True)  # ranges untouched (no scale aug)


@pytest.mark.parametrize("translate", [0.0, 0.1])
def test_stretch_fills_the_square_and_boxes_map_back_exactly(translate):
    # AOT's 2448 x 2048 aspect at a quarter of the size, stretched to a square as the paper does
    sample = blob_samples(1, h=512, w=612, seed=7)[0]
    labels = object_labels(sample.meta)
    aug = AugmentConfig(hflip=0.0, translate=translate, brightness=0.0, contrast=0.0)
    lb = letterbox(sample.image, labels, 640, aug=aug, rng=np.random.default_rng(1), resize="stretch")
    assert lb.ratio == pytest.approx((640 / 612, 640 / 512))
    if translate == 0:
        import cv2

        # no padding at all: the whole canvas is the frame, resized once
        assert np.array_equal(lb.image, cv2.resize(sample.image, (640, 640), interpolation=cv2.INTER_AREA))
    back = to_frame_pixels(cxcywh_to_xyxy(torch.from_numpy(lb.labels[:, 1:5]).double()), lb.ratio, lb.offset,
                           lb.frame_wh)
    want = torch.tensor([[o["x"], o["y"], o["x"] + o["w"], o["y"] + o["h"]] for o in sample.meta["objects"]],
                        dtype=torch.float64)
    assert len(back) == len(want) and (back - want).abs().max() < 1e-4
    # the bright object lands where its stretched box says
    x1, y1, x2, y2 = (int(round(float(v))) for v in cxcywh_to_xyxy(torch.from_numpy(lb.labels[0, 1:5])))
    assert lb.image[y1 + 1:y2 - 1, x1 + 1:x2 - 1].mean() > 200


def test_predictions_of_a_stretched_input_land_on_the_objects():
    """A detection at an object's place in the stretched input comes back as that object's frame box."""
    from models.data import collate
    from models.predict import detection_rows, Detections

    sample = blob_samples(1, h=512, w=612, seed=8)[0]
    lb = letterbox(sample.image, object_labels(sample.meta), 640, resize="stretch")
    batch = collate([lb], [sample.key])
    boxes = cxcywh_to_xyxy(torch.from_numpy(lb.labels[:, 1:5]))
    n = len(boxes)
    det = Detections(boxes, torch.full((n,), 0.9), torch.zeros(n, dtype=torch.long), torch.zeros(n, 0))
    rows = detection_rows(sample.key, det, batch.ratios[0], batch.offsets[0], batch.frame_whs[0])
    for row, o in zip(rows, sample.meta["objects"]):
        assert (row["x"], row["y"], row["w"], row["h"]) == pytest.approx((o["x"], o["y"], o["w"], o["h"]), abs=1e-4)


def test_hflip_mirrors_boxes():
    sample = blob_samples(1, seed=5)[0]
    labels = object_labels(sample.meta)
    aug = AugmentConfig(hflip=1.0, translate=0.0, brightness=0.0, contrast=0.0)
    lb = letterbox(sample.image, labels, 64, aug=aug, rng=np.random.default_rng(0))
    assert np.allclose(lb.labels[:, 1], 64 - labels[:, 1])   # ratio 1 for a 64 px wide frame
    assert np.array_equal(lb.image[:48], sample.image[:, ::-1])


def test_crop_window_holds_an_object_at_native_scale_and_maps_back_to_the_frame():
    from models.data import crop_window, prepare, sample_rng

    sample = blob_samples(1, h=268, w=320, seed=4)[0]
    labels = object_labels(sample.meta)
    lb = letterbox(sample.image, labels, 320)
    held = set()
    for i in range(40):
        c = crop_window(lb, 160, sample_rng(0, 0, i, stream=1))
        assert c.image.shape == (160, 160) and c.ratio == lb.ratio   # same scale: ranges stay true
        ox, oy = (-int(v) for v in c.offset)
        assert np.array_equal(c.image, lb.image[oy:oy + 160, ox:ox + 160])
        whole = [j for j, row in enumerate(labels)
                 if ox <= row[1] - row[3] / 2 and row[1] + row[3] / 2 <= ox + 160
                 and oy <= row[2] - row[4] / 2 and row[2] + row[4] / 2 <= oy + 160]
        assert whole, "every window holds one object whole"
        held.update(whole)
        # boxes come back to the frame through the crop's offset, as predictions do
        back = to_frame_pixels(cxcywh_to_xyxy(torch.from_numpy(c.labels[:, 1:5]).double()), c.ratio, c.offset,
                               c.frame_wh)
        for j in whole:
            o = sample.meta["objects"][j]
            want = torch.tensor([o["x"], o["y"], o["x"] + o["w"], o["y"] + o["h"]], dtype=torch.float64)
            assert (back - want).abs().max(dim=1).values.min() < 1e-4
    assert held == set(range(len(labels))), "each object is the chosen one of some window"
    # its own RNG stream: the augmentation draws of the same sample are the same with and without the crop
    aug = AugmentConfig(hflip=0.5, translate=0.1, brightness=0.1, contrast=0.2)
    full = prepare(sample, 3, 320, aug=aug, seed=1, epoch=2)
    cut = prepare(sample, 3, 320, aug=aug, seed=1, epoch=2, crop=160)
    ox, oy = (int(full.offset[k] - cut.offset[k]) for k in (0, 1))
    assert np.array_equal(cut.image, full.image[oy:oy + 160, ox:ox + 160])
    again = prepare(sample, 3, 320, aug=aug, seed=1, epoch=2, crop=160)
    assert np.array_equal(again.image, cut.image) and np.array_equal(again.labels, cut.labels, equal_nan=True)


def test_crop_window_of_a_frame_without_objects_and_of_a_larger_object():
    from models.data import crop_window

    empty = letterbox(np.full((268, 320), 90, np.uint8), object_labels({}), 320)
    c = crop_window(empty, 96, np.random.default_rng(0))
    assert c.image.shape == (96, 96) and len(c.labels) == 0
    big = {"objects": [{"class": "Helicopter", "x": 20.0, "y": 30.0, "w": 200.0, "h": 50.0, "range_m": 300.0}]}
    lb = letterbox(np.full((268, 320), 90, np.uint8), object_labels(big), 320)
    c = crop_window(lb, 160, np.random.default_rng(0))
    # centred on the box, which is cut to the window; its range is kept
    assert c.offset[0] == -40.0 and c.labels[0, 3] == pytest.approx(160.0) and c.labels[0, 5] == 300.0
    with pytest.raises(ValueError, match="crop must be in"):
        crop_window(lb, 400, np.random.default_rng(0))




def test_crop_window_favours_small_objects_by_the_power_of_their_side():
    """train.crop_small_power p: the window's object is drawn with probability ~ side^-p (side = sqrt(w h)); a
    6 x 6 bird beside a 96 x 24 helicopter (side 48) gets 8^p times the helicopter's share of the windows."""
    from models.data import crop_window

    meta = {"objects": [{"class": "Helicopter", "x": 10.0, "y": 20.0, "w": 96.0, "h": 24.0, "range_m": 300.0},
                        {"class": "Bird", "x": 250.0, "y": 200.0, "w": 6.0, "h": 6.0, "range_m": 900.0}]}
    lb = letterbox(np.full((268, 320), 90, np.uint8), object_labels(meta), 320)

    def bird_share(power: float, n: int = 900) -> float:
        rng = np.random.default_rng(7)
        hits = 0
        for _ in range(n):
            c = crop_window(lb, 160, rng, small_power=power)
            hits += any(row[5] == 900.0 and row[3] == 6.0 for row in c.labels)   # the bird whole in the window
        return hits / n

    # the two objects are 240 px apart: a 160 px window holds the one it was drawn around, never both whole
    assert bird_share(0.0) == pytest.approx(0.5, abs=0.06)
    assert bird_share(1.0) == pytest.approx(8 / 9, abs=0.04)
    assert bird_share(2.0) == pytest.approx(64 / 65, abs=0.02)
    with pytest.raises(ValueError, match="small_power must be >= 0"):
        crop_window(lb, 160, np.random.default_rng(0), small_power=-1.0)
def test_postprocess_decodes_one_confident_anchor():
    anchors = make_anchors((64, 64), (8, 16, 32))
    raw = torch.full((1, len(anchors.strides), 4 + 1 + 6 + 1), -10.0)
    raw[..., :4] = 0.0
    i = 9  # stride 8, grid cell (1, 1)
    raw[0, i, :4] = torch.tensor([0.5, 0.5, np.log(2.0), np.log(1.0)])
    raw[0, i, 4] = 10.0
    raw[0, i, 5 + 2] = 10.0
    raw[0, i, 11] = 3.5
    det = postprocess(raw, anchors, 6, PredictConfig(input_size=64, conf_threshold=0.5))[0]
    assert det.classes.tolist() == [2]
    assert torch.allclose(det.boxes, torch.tensor([[4.0, 8.0, 20.0, 16.0]]))   # centre (12, 12), 16 x 8
    assert det.scores.item() == pytest.approx(torch.sigmoid(torch.tensor(10.0)).item() ** 2)
    assert det.depth_raw.tolist() == [[3.5]]


@pytest.mark.parametrize("codec", [None, RegressionCodec()])
def test_predictions_round_trip_through_the_parquet_contract(tmp_path, codec):
    torch.manual_seed(0)
    model = build_yolox(codec.num_outputs if codec else 0)
    samples = blob_samples(3, seed=6)
    cfg = PredictConfig(input_size=64, conf_threshold=0.0, max_detections=7, batch=2)
    rows = list(predict_samples(model, samples, cfg, codec=codec, progress=False))
    assert len(rows) == 3 * 7
    table = to_table(rows)
    path = tmp_path / "test.parquet"
    write_predictions(path, table)
    back = read_predictions(path)
    assert back.equals(table)
    df = back.to_pandas()
    assert list(df["key"]) == sorted(df["key"])
    assert (df["x"] >= 0).all() and (df["x"] + df["w"] <= 64 + 1e-9).all() and (df["y"] + df["h"] <= 48 + 1e-9).all()
    if codec is None:
        assert df["depth_m"].isna().all()
    else:
        assert df["depth_m"].notna().all()
    assert df["depth_probs"].isna().all()
    # deterministic: the same model and frames give the same rows
    assert to_table(list(predict_samples(model, samples, cfg, codec=codec, progress=False))).equals(table)


def test_runtime_benchmark_reports_the_contract_fields_and_times_interpolation():
    import os

    from models.depth.codec import build_codec
    from models.runtime import benchmark, cpu_model

    codec = build_codec({"head": "classification", "loss": "sa_sl1"})
    model = build_yolox(codec.num_outputs)
    cfg = PredictConfig(input_size=64, conf_threshold=0.0)
    plain = benchmark(model, cfg, codec=codec, runs=2, warmup=1, device="cpu")
    with_fit = benchmark(model, cfg, codec=codec, runs=2, warmup=1, device="cpu", interpolation="sinfit")
    assert plain["parameters"] == 5_201_369 and plain["precision"] == "fp32" and plain["input_size"] == 64
    assert plain["interpolation"] == "none" and with_fit["interpolation"] == "sinfit"
    # each runtime JSON says what machine made it
    assert plain["threads"] == torch.get_num_threads() == 1 and plain["torch"] == torch.__version__
    assert plain["machine"] == f"{cpu_model()} ({os.cpu_count()} cores)" and cpu_model()
    assert plain["device"].startswith("cpu (1 threads")


class _DriftingClock:
    """A machine that slows down as it runs: the n-th timed call takes 1 + n / 100 ms (no real sleeping)."""

    cuda = False

    def __init__(self):
        self.n, self.order = 0, []

    def time_ms(self, fn) -> float:
        fn()
        self.n += 1
        return 1.0 + self.n / 100


def _timed_rows(names, clock):
    from models.runtime import TimedRow

    class Model(torch.nn.Module):
        def __init__(self, name):
            super().__init__()
            self.name = name

        def forward(self, x):
            clock.order.append(self.name)
            return x

    return [TimedRow(n, n, "none", Model(n), torch.zeros(1), lambda: None, {"device": "cpu"}) for n in names]


def test_runtime_rows_take_turns_so_that_a_drift_falls_on_every_row_alike():
    from models.runtime import time_rows

    clock = _DriftingClock()
    out = time_rows(_timed_rows(("a", "b", "c"), clock), runs=3, rounds=6, warmup=2, timer=clock)
    # warm-up first, untimed; then each round rotates the order (a b c, b c a, c a b, ...)
    assert clock.order[:6] == ["a", "a", "b", "b", "c", "c"]
    firsts = [clock.order[6 + k * 12] for k in range(6)]    # a round: 3 rows x (1 untimed + 3 timed calls)
    assert firsts == ["a", "b", "c", "a", "b", "c"]
    ms = [out[n]["inference_ms"] for n in ("a", "b", "c")]
    # the same work: within 5 % of each other although the machine slowed by 70 % over the run
    assert max(ms) / min(ms) < 1.05 and clock.n == 6 * 3 * 2 * 3
    assert all(out[n]["inference_ms_spread"][0] <= out[n]["inference_ms"] <= out[n]["inference_ms_spread"][1]
               for n in ("a", "b", "c"))
    assert out["a"]["rounds"] == 6 and out["a"]["runs"] == 3
    # timed one after the other instead, the last row would carry the whole drift
    clock = _DriftingClock()
    alone = [time_rows(_timed_rows((n,), clock), runs=3, rounds=6, warmup=2, timer=clock)[n]["inference_ms"]
             for n in ("a", "b", "c")]
    assert max(alone) / min(alone) > 1.3


def test_runtime_config_defaults_equal_params_yaml_and_are_strict():
    from dataclasses import asdict

    from models.runtime import RuntimeConfig
    from pipeline.core.params import project_section

    section = project_section("runtime")
    assert asdict(RuntimeConfig.from_params(section)) == asdict(RuntimeConfig())
    assert set(section) - {"models", "seed"} == set(asdict(RuntimeConfig()))   # the stage reads models and seed
    with pytest.raises(ValueError, match=r"runtime\.runs: expected int, got 2\.5"):
        RuntimeConfig.from_params({"runs": 2.5})
    with pytest.raises(ValueError, match=r"runtime: unknown key\(s\) \['run'\]"):
        RuntimeConfig.from_params({"run": 3})


def test_predict_config_defaults_equal_params_yaml_and_are_strict():
    from dataclasses import asdict

    from pipeline.core.params import project_section

    predict, train = project_section("predict"), project_section("train")
    assert asdict(PredictConfig.from_params(predict, train)) == asdict(PredictConfig())
    assert set(predict) - {"splits"} == set(asdict(PredictConfig())) - {"input_size", "resize"}
    assert PredictConfig.from_params({}, {"input_size": 640, "resize": "stretch"}).resize == "stretch"
    with pytest.raises(ValueError, match=r"predict\.max_detections: expected int, got 99\.5"):
        PredictConfig.from_params({"max_detections": 99.5}, {})
    with pytest.raises(ValueError, match=r"predict: unknown key\(s\) \['input_size'\]"):
        PredictConfig.from_params({"input_size": 640}, {})


def test_a_checkpoint_loads_for_inference_with_its_ema_weights(tmp_path):
    from models.checkpoint import save_checkpoint
    from models.predict import load_for_inference
    from dataclasses import asdict

    torch.manual_seed(0)
    model, ema = build_yolox(1), build_yolox(1)
    save_checkpoint(tmp_path / "last.pt", {"model": model.state_dict(), "ema": ema.state_dict(),
                                           "network": asdict(model.config)})
    loaded = load_for_inference(tmp_path / "last.pt", "cpu", fuse=False)
    assert not loaded.training and next(loaded.parameters()).device.type == "cpu"
    for k, v in loaded.state_dict().items():
        assert torch.equal(v, ema.state_dict()[k]), k
    assert any(not torch.equal(v, model.state_dict()[k]) for k, v in loaded.state_dict().items())
    fused = load_for_inference(tmp_path / "last.pt", "cpu")  # what predict@ runs: BN folded, NHWC
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    x = torch.rand(1, 3, 64, 64) * 255
    with torch.no_grad():
        assert torch.allclose(fused(x.contiguous(memory_format=torch.channels_last)), loaded(x), rtol=1e-4,
                              atol=1e-4)


def test_cuda_asked_for_without_cuda_is_one_clear_line(monkeypatch):
    from models.device import DeviceError, resolve_device

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(DeviceError, match="no CUDA device") as info:
        resolve_device("cuda")
    assert "\n" not in str(info.value)
    assert resolve_device("auto").type == "cpu"
    with pytest.raises(DeviceError, match="expected auto | cpu"):
        resolve_device("tpu")


def test_decoding_ahead_uses_a_thread_only_where_a_core_is_free_and_never_changes_the_rows(monkeypatch):
    from models.data import prefetch_depth

    cpu, gpu = torch.device("cpu"), torch.device("cuda", 0)   # a device object only: nothing runs on it
    monkeypatch.setattr(torch, "get_num_threads", lambda: 2)
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    assert prefetch_depth(cpu) == 0 and prefetch_depth(gpu) == 2
    monkeypatch.setattr("os.cpu_count", lambda: 16)
    assert prefetch_depth(cpu) == 1
    monkeypatch.undo()
    torch.manual_seed(0)
    model = build_yolox(0).eval()
    samples = blob_samples(5, seed=3)
    cfg = PredictConfig(input_size=64, batch=2, conf_threshold=0.0)
    rows = {w: list(predict_samples(model, samples, cfg, progress=False, workers=w)) for w in (None, 0, 2)}
    assert rows[0] and rows[None] == rows[0] == rows[2]
