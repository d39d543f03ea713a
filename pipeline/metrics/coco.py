"""COCO mAP@[.5:.95] and mAP@.5 with pycocotools itself, on COCO objects built in memory.

Every frame of the split is an image (empty ones too, so that their detections count as false positives);
categories are ``pipeline.aot.CLASSES`` (id = index + 1); iscrowd 0; area = w * h; maxDets 100 as COCO.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from pipeline.aot.classes import CLASSES
from pipeline.metrics.detections import Detections
from pipeline.metrics.groundtruth import GroundTruth


def _categories() -> list[dict]:
    return [{"id": i + 1, "name": name, "supercategory": "airborne"} for i, name in enumerate(CLASSES)]


def _index(dataset: dict) -> COCO:
    coco = COCO()
    coco.dataset = dataset
    with contextlib.redirect_stdout(io.StringIO()):
        coco.createIndex()
    return coco


def gt_coco(gt: GroundTruth) -> COCO:
    images = [{"id": i + 1, "file_name": k, "width": int(w), "height": int(h)}
              for i, (k, w, h) in enumerate(zip(gt.keys, gt.width, gt.height))]
    annotations = [
        {"id": j + 1, "image_id": int(f) + 1, "category_id": int(c) + 1, "bbox": [float(v) for v in b],
         "area": float(b[2] * b[3]), "iscrowd": 0}
        for j, (f, c, b) in enumerate(zip(gt.obj_frame, gt.labels, gt.boxes))
    ]
    return _index({"images": images, "annotations": annotations, "categories": _categories()})


def detections_coco(gt_dataset: dict, det: Detections) -> COCO:
    """The result set as ``COCO.loadRes`` would build it for bbox results (ids from 1, area = w * h)."""
    annotations = [
        {"id": j + 1, "image_id": int(f) + 1, "category_id": int(c) + 1, "bbox": [float(v) for v in b],
         "area": float(b[2] * b[3]), "score": float(s), "iscrowd": 0}
        for j, (f, c, b, s) in enumerate(zip(det.frame, det.labels, det.boxes, det.scores))
    ]
    return _index({"images": list(gt_dataset["images"]), "annotations": annotations,
                   "categories": list(gt_dataset["categories"])})


def summarize(evaluator: COCOeval, category: int | None = None) -> dict[str, float | None]:
    """mAP@[.5:.95] and mAP@.5 over all areas at maxDets 100, as ``COCOeval.summarize`` (stats[0], stats[1]);
    ``category`` (an index into CLASSES): that category's AP alone."""
    precision = evaluator.eval["precision"][:, :, :, 0, -1]   # [T, R, K] area 'all', maxDets 100
    if category is not None:
        precision = precision[:, :, category:category + 1]

    def mean(p: np.ndarray) -> float | None:
        p = p[p > -1]
        return float(p.mean()) if p.size else None

    iou = evaluator.params.iouThrs
    return {"map": mean(precision), "map50": mean(precision[np.flatnonzero(np.isclose(iou, 0.5))])}


def evaluated(gt: GroundTruth, det: Detections, *, cocogt: COCO | None = None) -> COCOeval:
    """pycocotools' evaluation of ``det`` against ``gt``, evaluated and accumulated."""
    cocogt = cocogt or gt_coco(gt)
    cocodt = detections_coco(cocogt.dataset, det)
    evaluator = COCOeval(cocogt, cocodt, iouType="bbox")
    # mAP and mAP@.5 read only the 'all' area range: evaluating the other three (small/medium/large) would
    # quadruple the work without changing them.
    evaluator.params.areaRng, evaluator.params.areaRngLbl = evaluator.params.areaRng[:1], ["all"]
    with contextlib.redirect_stdout(io.StringIO()):
        evaluator.evaluate()
        evaluator.accumulate()
    return evaluator


def coco_map(gt: GroundTruth, det: Detections, *, cocogt: COCO | None = None) -> dict[str, float | None]:
    """{"map", "map50"} in [0, 1]; None when the split has no ground-truth object at all."""
    return summarize(evaluated(gt, det, cocogt=cocogt))


def coco_map_by_class(gt: GroundTruth, det: Detections) -> dict[int, dict[str, float | None]]:
    """Per category index with a truth: its {"map", "map50"}. COCOeval matches, truncates (maxDets) and
    accumulates every category on its own, so one evaluation gives each class's AP exactly as an evaluation of that
    class alone would."""
    evaluator = evaluated(gt, det)
    return {k: summarize(evaluator, k) for k in range(len(CLASSES)) if (gt.labels == k).any()}
