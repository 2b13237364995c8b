"""OpenAD's segmentation metrics from an accumulated confusion matrix."""
from dataclasses import dataclass

import numpy as np


@dataclass
class SegmentationScores:
    """mIoU, overall accuracy and mean class accuracy (percent), plus per-class IoU."""

    miou: float
    accuracy: float
    mean_class_accuracy: float
    per_class_iou: dict
    classes_present: int


def confusion(predicted: np.ndarray, target: np.ndarray, num_classes: int) -> np.ndarray:
    """Return the (target, predicted) count matrix."""
    index = np.asarray(target).reshape(-1) * num_classes + np.asarray(predicted).reshape(-1)
    return np.bincount(index, minlength=num_classes ** 2).reshape(num_classes, num_classes)


def scores_from_confusion(matrix: np.ndarray, class_names) -> SegmentationScores:
    """Average over the classes that occur in the ground truth (absent ones have no defined IoU)."""
    matrix = matrix.astype(np.float64)
    true_positive = np.diag(matrix)
    support = matrix.sum(axis=1)
    predicted = matrix.sum(axis=0)
    present = support > 0
    iou = true_positive / np.maximum(support + predicted - true_positive, 1.0)
    class_accuracy = true_positive / np.maximum(support, 1.0)
    return SegmentationScores(
        miou=float(100.0 * iou[present].mean()) if present.any() else 0.0,
        accuracy=float(100.0 * true_positive.sum() / max(matrix.sum(), 1.0)),
        mean_class_accuracy=float(100.0 * class_accuracy[present].mean()) if present.any() else 0.0,
        per_class_iou={name: float(100.0 * iou[i]) for i, name in enumerate(class_names) if present[i]},
        classes_present=int(present.sum()))
