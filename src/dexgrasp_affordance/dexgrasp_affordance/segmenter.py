"""Inference: score every point of an object cloud for a free-text affordance.

The network sees ``cloud_size`` points of the normalized cloud; scores go back to every input
point through its nearest network point. A free text takes the slot of its closest training label
and competes, in the per-point softmax, with the other training labels (``none`` included). Two
ways to fill the slot (``text_mode``):

* ``open``: the text's own MiniLM embedding (OpenAD's open-vocabulary scoring; what the evaluation's
  unseen-synonym rows measure);
* ``nearest``: the closest training label's embedding; the text only chooses the label. With
  MiniLM this is the more reliable of the two for phrases ("hold it by the handle" -> grasp), whose
  own embeddings lose to near-synonyms such as "wrap grasp" (see reports/evaluation.md).

The score of a point is its softmax probability for the text divided by the probability of the
point's most likely label: 1 where the text is the arg-max label (OpenAD's per-point labelling,
the region the paper keeps as P_aff), 0.5 where it is half as likely as the best. Raw 19-way
probabilities are small even where a label wins (0.2-0.4), so a fixed threshold on them would
give empty regions; the ratio keeps ``score >= threshold`` consistent with the arg-max.
"""
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from dexgrasp_hands.objects import estimate_normals

from .checkpoint import default_checkpoint, load_checkpoint
from .data.views import normalize_cloud
from .labels import LabelMatch, TextEncoder, label_to_text, nearest_labels
from .tasks import (DEFAULT_MIN_LABEL_SIMILARITY, DEFAULT_MIN_TASK_SIMILARITY, group_scores,
                    TASK_REGION_THRESHOLD, TaskMatch, TaskResolver)

MIN_POINTS = 16
NEAREST_FOR_NORMALS = 4   # network points considered per input point when mapping scores back by normal
TEXT_MODES = ('nearest', 'open')
# Orientations the network scores a cloud in (model.RotationEnsemble): 8 beat 1 and 4 on the held-out
# procedural rows of evaluate_affordance (README, *Rotation ensemble*), for 42 ms more per 2048-point cloud.
DEFAULT_ROTATIONS = 8
MAX_ROTATIONS = 16


class SegmentationError(ValueError):
    """Input the segmenter refuses (empty text, too few or non-finite points); says what is wrong."""


@dataclass
class AffordanceResult:
    """Per-point scores for one text, the label slot it took and how well it matched."""

    scores: np.ndarray        # (N,) float32 in [0, 1]: p(text) / max_label p(label), one per input point
    match: LabelMatch         # training labels closest to the text, best first
    threshold: float
    probabilities: np.ndarray = None  # (N,) raw softmax probability of the text

    @property
    def region(self) -> np.ndarray:
        """Return the boolean mask of points at or above the threshold (P_aff of the paper)."""
        return self.scores >= self.threshold


@dataclass
class TaskSegmentation:
    """A task text on one cloud: the task understood, its hold and free scores, the paper's label score."""

    task: TaskMatch           # how the text was understood (task, similarity, hold and free labels)
    label_match: LabelMatch   # the training labels nearest to the text itself (the paper's region)
    scores: np.ndarray        # (N,) the nearest label's score, as ``segment`` gives it (paper mode)
    hold: np.ndarray          # (N,) pooled score of the task's hold labels, 1 where they win
    free: np.ndarray          # (N,) pooled score of the task's free labels (zeros when none)
    threshold: float

    @property
    def hold_region(self) -> np.ndarray:
        """Points the grasp should touch: a hold label is their most likely label (near-ties: free)."""
        return (self.hold >= TASK_REGION_THRESHOLD) & ~self.free_region

    @property
    def free_region(self) -> np.ndarray:
        """Points the grasp must leave free: a free label is their most likely label."""
        return self.free >= TASK_REGION_THRESHOLD


class AffordanceSegmenter:
    """A loaded checkpoint plus the text encoder; thread-safe for one call at a time per instance."""

    def __init__(self, checkpoint: Path | str | None = None, device: str = 'cpu',
                 cloud_size: int | None = None, seed: int = 0, rotations: int = DEFAULT_ROTATIONS):
        """Load ``checkpoint`` (default: the shipped one) onto ``device``.

        ``rotations`` > 1 averages the network over that many fixed rotations of each cloud
        (``model.RotationEnsemble``): steadier regions for ``rotations`` times the network's time.
        """
        self.checkpoint = Path(checkpoint) if checkpoint else default_checkpoint()
        self.device = device
        self.rotations = int(rotations)
        self.model, self.config, self.labels, cache, _ = load_checkpoint(self.checkpoint, device,
                                                                         self.rotations)
        self.encoder = TextEncoder(device='cpu', cache=cache)
        self.label_embeddings = self.encoder.encode(self.labels)
        self.cloud_size = int(cloud_size or self.config.model.num_points)
        self.seed = seed
        self._resolver = None

    def resolver(self, min_task_similarity: float = DEFAULT_MIN_TASK_SIMILARITY,
                 min_label_similarity: float = DEFAULT_MIN_LABEL_SIMILARITY) -> TaskResolver:
        """Return the task resolver on this segmenter's encoder (built once; thresholds as given)."""
        if self._resolver is None:
            self._resolver = TaskResolver(self.encoder, labels=self.labels)
        self._resolver.min_task_similarity = min_task_similarity
        self._resolver.min_label_similarity = min_label_similarity
        return self._resolver

    def match(self, text: str, top_k: int = 3) -> LabelMatch:
        """Return the training labels nearest to ``text`` with their cosine similarities."""
        embedding = self.encoder.encode([text])[0]
        return nearest_labels(embedding, self.label_embeddings, self.labels, text=text, top_k=top_k)

    def _network_cloud(self, points: np.ndarray, viewpoint=None) -> 'NetworkView':
        """Check the cloud and pick the network's points (and normals, for a network that reads them).

        Normals are estimated on the input cloud as in training (where the network's points are half of
        a cloud the normals were estimated on); ``viewpoint`` is the camera position of a single view
        (the origin of a camera frame), None for a full cloud.
        """
        points = np.asarray(points, dtype=np.float32)
        if points.ndim != 2 or points.shape[1] != 3:
            raise SegmentationError(f'cloud has shape {points.shape}; expected (N, 3)')
        if len(points) < MIN_POINTS:
            raise SegmentationError(f'cloud has {len(points)} points; need at least {MIN_POINTS}')
        if not np.isfinite(points).all():
            bad = int((~np.isfinite(points).all(axis=1)).sum())
            raise SegmentationError(f'cloud has {bad} of {len(points)} points with NaN or inf coordinates')
        # A fixed seed: the same cloud always gives the same scores.
        rng = np.random.default_rng(self.seed)
        index = rng.choice(len(points), self.cloud_size, replace=len(points) < self.cloud_size)
        normals = estimate_normals(points, viewpoint=viewpoint) if self.config.model.normals else None
        return NetworkView(points, index, normals)

    @torch.no_grad()
    def _probabilities(self, view: 'NetworkView', label_texts) -> np.ndarray:
        """Return the (M, L) softmax over ``label_texts`` of the network's points of ``view``."""
        normalized, _, _ = normalize_cloud(view.sampled)
        if view.normals is not None:
            normalized = np.concatenate([normalized, view.normals[view.index]], axis=1)
        embeddings = torch.as_tensor(self.encoder.encode(label_texts), device=self.device)
        xyz = torch.as_tensor(normalized, device=self.device).unsqueeze(0)
        logits = self.model(xyz, embeddings)[0]
        return torch.softmax(logits, dim=-1).cpu().numpy()

    def probabilities(self, points: np.ndarray, label_texts, viewpoint=None) -> tuple:
        """Return (network points in the input frame, (M, L) softmax over ``label_texts``)."""
        view = self._network_cloud(points, viewpoint)
        return view.sampled, self._probabilities(view, label_texts)

    def predict_labels(self, points: np.ndarray, label_texts, viewpoint=None) -> np.ndarray:
        """Return the arg-max label index (into ``label_texts``) for every input point."""
        view = self._network_cloud(points, viewpoint)
        return view.to_input_points(self._probabilities(view, label_texts).argmax(axis=1))

    def segment(self, points: np.ndarray, text: str, threshold: float = 0.5,
                text_mode: str = 'nearest', viewpoint=None) -> AffordanceResult:
        """Score every input point for ``text``; raise SegmentationError on unusable input."""
        text = (text or '').strip()
        if not text:
            raise SegmentationError('text is empty; give an affordance such as "grasp" or "pour"')
        if text_mode not in TEXT_MODES:
            raise SegmentationError(f'text_mode {text_mode!r}; expected one of {TEXT_MODES}')
        match = self.match(text)
        slot = self.labels.index(match.best_label)
        label_texts = [label_to_text(label) for label in self.labels]
        if text_mode == 'open':
            label_texts[slot] = text
        view = self._network_cloud(points, viewpoint)
        probabilities = self._probabilities(view, label_texts)
        relative = relative_scores(probabilities, slot)
        return AffordanceResult(scores=view.to_input_points(relative).astype(np.float32),
                                match=match, threshold=threshold,
                                probabilities=view.to_input_points(probabilities[:, slot]))

    def segment_task(self, points: np.ndarray, text: str, threshold: float = 0.5, text_mode: str = 'nearest',
                     task: TaskMatch | None = None, viewpoint=None) -> TaskSegmentation:
        """Score every point for the hold and free parts of the task ``text`` means, in one network pass.

        ``task`` is the text's resolution when the caller already has it (default: ``resolver()``'s);
        ``viewpoint`` the camera position of a single-view cloud (None: a full cloud).
        Raises TaskRefused for a text that names no task or label, SegmentationError for a bad cloud.
        """
        task = task if task is not None else self.resolver().resolve(text)
        text = text.strip()
        if text_mode not in TEXT_MODES:
            raise SegmentationError(f'text_mode {text_mode!r}; expected one of {TEXT_MODES}')
        label_match = self.match(text)
        slot = self.labels.index(label_match.best_label)
        label_texts = [label_to_text(label) for label in self.labels]
        view = self._network_cloud(points, viewpoint)
        closed = self._probabilities(view, label_texts)
        if text_mode == 'open':
            label_texts[slot] = text
            opened = self._probabilities(view, label_texts)
        else:
            opened = closed
        hold, free = group_scores(closed, self.labels, task.task)
        values = np.stack([relative_scores(opened, slot), hold, free], axis=1)
        scores, hold, free = view.to_input_points(values).T.astype(np.float32)
        return TaskSegmentation(task, label_match, scores, hold, free, threshold)


@dataclass
class NetworkView:
    """An input cloud, the points of it the network sees, and the cloud's normals (None: xyz network)."""

    points: np.ndarray            # (N, 3) the input cloud
    index: np.ndarray             # (M,) the network's points, indices into ``points``
    normals: np.ndarray = None    # (N, 3) estimated normals of the input cloud

    @property
    def sampled(self) -> np.ndarray:
        """Return the network's points (M, 3)."""
        return self.points[self.index]

    def to_input_points(self, values: np.ndarray) -> np.ndarray:
        """Give each input point the value of its nearest network point (on the same side of a wall).

        With normals, among the few nearest network points the nearest one facing the same way wins:
        the inner wall of a cup must not take the outer wall's scores 4 mm away.
        """
        tree = cKDTree(self.sampled)
        if self.normals is None:
            return values[tree.query(self.points, k=1)[1]]
        distance, nearest = tree.query(self.points, k=NEAREST_FOR_NORMALS)
        facing = (self.normals[self.index][nearest] * self.normals[:, None, :]).sum(axis=-1) > 0
        best = np.argmin(np.where(facing, distance, distance + 1e6), axis=1)   # none facing: the nearest
        return values[nearest[np.arange(len(nearest)), best]]


def relative_scores(probabilities: np.ndarray, slot: int) -> np.ndarray:
    """Return p(slot) / max_label p(label) per point: 1 exactly where ``slot`` is the arg-max."""
    return probabilities[..., slot] / np.maximum(probabilities.max(axis=-1), 1e-12)
