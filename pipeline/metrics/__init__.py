"""Evaluation (numpy, no torch): COCO mAP, the paper's Fitness score, MALE, the depth-bin confusion."""

from pipeline.metrics.evaluate import Evaluation, evaluate, run_evaluation
from pipeline.metrics.groundtruth import GroundTruth, load_groundtruth

__all__ = ["Evaluation", "GroundTruth", "evaluate", "load_groundtruth", "run_evaluation"]
