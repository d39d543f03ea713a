"""What the class mean of COCO's mAP hides: AP per class, the class-agnostic mAP and which class each truth was
detected as.

mAP is the mean over the classes with a truth in the split, so a class the detector finds in the right place but
names wrong scores 0 however well its boxes sit. Report-side only (``evaluate@<variant>``, ``aotdepth evaluate``):
the validation inside training does not import it, so a change here re-runs no training.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from pipeline.aot.classes import CLASSES
from pipeline.metrics.coco import coco_map, coco_map_by_class
from pipeline.metrics.detections import Detections
from pipeline.metrics.groundtruth import GroundTruth
from pipeline.metrics.matching import match


def ap_by_class(gt: GroundTruth, det: Detections) -> dict[str, dict[str, Any]]:
    """AP@[.5:.95] and AP@.5 of each class with a truth in the split (CLASSES order), its truths and detections.
    COCOeval scores every category on its own, so one class's AP is COCO's mAP of that class alone over the same
    frames, and mAP is the mean of these (pipeline.metrics.coco.coco_map_by_class: one evaluation for all)."""
    aps = coco_map_by_class(gt, det)
    return {CLASSES[k]: {"ap": res["map"], "ap50": res["map50"], "truths": int((gt.labels == k).sum()),
                         "detections": int((det.labels == k).sum())} for k, res in aps.items()}


def class_agnostic_map(gt: GroundTruth, det: Detections) -> dict[str, float | None]:
    """COCO's mAP and mAP@.5 with every truth and detection as one class (a box of the wrong class counts):
    what localisation alone scores."""
    return coco_map(replace(gt, labels=np.zeros_like(gt.labels)), replace(det, labels=np.zeros_like(det.labels)))


def class_confusion(gt: GroundTruth, det: Detections, t_c: float = 0.0, iou: float = 0.5) -> dict[str, Any]:
    """Which class each truth was detected as: the detections with score >= ``t_c`` matched to the truths
    class-agnostically (COCO's greedy rule at IoU >= ``iou``: any class may take any truth); per true class with a
    truth, how many a detection of each class took and how many none did ("missed")."""
    keep = det.scores >= t_c
    taken = match(gt.obj_frame, gt.boxes, det.frame[keep], det.boxes[keep], det.scores[keep], np.array([iou]))[:, 0]
    n_cls = len(CLASSES)
    detected_as = np.full(len(gt.labels), n_cls, np.int64)   # n_cls: missed
    hit = taken >= 0
    detected_as[taken[hit]] = det.labels[keep][hit]
    matrix = np.zeros((n_cls, n_cls + 1), np.int64)
    np.add.at(matrix, (gt.labels, detected_as), 1)
    columns = [*CLASSES, "missed"]
    return {"t_c": round(float(t_c), 2), "iou": iou,
            "by_true_class": {name: dict(zip(columns, map(int, row))) for name, row in zip(CLASSES, matrix)
                              if row.sum()}}


def _round(v: float | None) -> float | None:
    return None if v is None else round(float(v), 6)


def class_breakdown(gt: GroundTruth, det: Detections) -> dict[str, Any]:
    """The evaluation's entries for this: ``map_class_agnostic``, ``map50_class_agnostic``, ``map_by_class`` and
    ``class_confusion`` (every detection, as AP sees them)."""
    agnostic = class_agnostic_map(gt, det)
    return {"map_class_agnostic": _round(agnostic["map"]), "map50_class_agnostic": _round(agnostic["map50"]),
            "map_by_class": {name: {**c, "ap": _round(c["ap"]), "ap50": _round(c["ap50"])}
                             for name, c in ap_by_class(gt, det).items()},
            "class_confusion": class_confusion(gt, det)}
