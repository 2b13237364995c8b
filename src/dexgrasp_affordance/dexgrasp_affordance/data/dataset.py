"""Deterministic training and evaluation sets, and a loader that augments them.

A sample is a normalized (N, 3) cloud with one label index per point (into ``SEEN_LABELS``), and for a
network that reads normals, the (N, 3) normals estimated as at inference.
Procedural object ``i`` of a split is made from ``default_rng([seed, split, i])``, so the same
config always yields the same clouds; nothing is downloaded and the sets are small enough to be
built at training time (and cached with ``np.savez`` for resume).
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..config import DataConfig
from ..labels import SEEN_LABELS
from .procedural import FAMILIES, make_object
from .real import qualified_name, sample_real
from .shapes import sample_parts
from .views import make_view

DENSE_POINTS = 4096           # surface samples before view selection and resampling
_SPLIT_CODE = {'train': 0, 'eval': 1}


@dataclass
class CloudSet:
    """Stacked clouds with per-point labels and a name per cloud (family or ContactDB object)."""

    points: np.ndarray                        # (M, N, 3) float32, normalized
    labels: np.ndarray                        # (M, N) int64
    names: list = field(default_factory=list)
    partial: np.ndarray = None                # (M,) bool: single-view cloud
    normals: np.ndarray = None                # (M, N, 3) float32 estimated normals, or None

    def inputs(self, index=slice(None), normals: bool = True) -> np.ndarray:
        """Return the network input of clouds ``index``: points, with their normals if asked and known."""
        if self.normals is None or not normals:
            return self.points[index]
        return np.concatenate([self.points[index], self.normals[index]], axis=-1)

    def __len__(self) -> int:
        """Return the number of clouds."""
        return len(self.points)

    def subset(self, mask) -> 'CloudSet':
        """Return the clouds where ``mask`` is true."""
        mask = np.asarray(mask)
        return CloudSet(self.points[mask], self.labels[mask], [n for n, m in zip(self.names, mask) if m],
                        self.partial[mask], None if self.normals is None else self.normals[mask])

    def label_counts(self) -> np.ndarray:
        """Return how many points carry each label."""
        return np.bincount(self.labels.reshape(-1), minlength=len(SEEN_LABELS))

    def save(self, path: Path):
        """Write the set to an ``.npz``."""
        extra = {} if self.normals is None else {'normals': self.normals}
        np.savez_compressed(path, points=self.points, labels=self.labels.astype(np.int8),
                            names=np.array(self.names), partial=self.partial, **extra)

    @classmethod
    def load(cls, path: Path) -> 'CloudSet':
        """Read a set written by ``save``."""
        data = np.load(path)
        return cls(data['points'], data['labels'].astype(np.int64), list(data['names']), data['partial'],
                   data['normals'] if 'normals' in data else None)


def _stack(samples) -> CloudSet:
    """Stack (points, labels, name, partial[, normals]) samples."""
    points, labels, names, partial = zip(*[sample[:4] for sample in samples])
    normals = np.stack([sample[4] for sample in samples]) if samples and len(samples[0]) > 4 else None
    return CloudSet(np.stack(points), np.stack(labels), list(names), np.array(partial, dtype=bool), normals)


def procedural_object(family: str, seed_sequence) -> tuple:
    """Return dense (points, labels) of one procedural object in metres."""
    return procedural_parts(family, seed_sequence)[1:]


def procedural_parts(family: str, seed_sequence) -> tuple:
    """Return (labelled mesh parts, dense points, labels) of one procedural object, as procedural_object."""
    rng = np.random.default_rng(seed_sequence)
    parts = make_object(family, rng)
    return (parts, *sample_parts(parts, DENSE_POINTS, rng, SEEN_LABELS))


def procedural_set(config: DataConfig, split: str, count: int, num_points: int,
                   views=('full', 'partial'), normals: bool = False) -> CloudSet:
    """Build ``count`` procedural objects of a split, cycling through the families.

    For training each object gets ``procedural_views`` views, each partial with probability
    ``partial_fraction`` and seen from its own random direction (a depth camera meets an object from any
    side, so several views of one shape teach more than one); for evaluation each object is rendered once
    per entry of ``views``.
    """
    families = sorted(FAMILIES)
    samples = []
    for i in range(count):
        family = families[i % len(families)]
        seed = [config.seed, _SPLIT_CODE[split], i]
        dense_points, dense_labels = procedural_object(family, seed)
        rng = np.random.default_rng(seed + [1])
        if split == 'train':
            chosen = ['partial' if rng.random() < config.partial_fraction else 'full'
                      for _ in range(config.procedural_views)]
        else:
            chosen = list(views)
        for view in chosen:
            points, labels, *estimated = make_view(dense_points, dense_labels, num_points, view == 'partial',
                                                   rng, rotate=config.random_rotation, normals=normals)
            samples.append((points, labels, family, view == 'partial', *estimated))
    return _stack(samples)


def real_set(config: DataConfig, names, variants: int, num_points: int, split: str,
             views=('full', 'partial'), normals: bool = False) -> CloudSet:
    """Clouds of labelled ContactDB meshes: ``variants`` random rotations/views of each."""
    samples = []
    for k, name in enumerate(names):
        dense_points, dense_labels = sample_real(name, DENSE_POINTS * 2,
                                                 np.random.default_rng([config.seed, 7, k]))
        rng = np.random.default_rng([config.seed, _SPLIT_CODE[split], 1000 + k])
        for v in range(variants):
            if split == 'train':
                chosen = ['partial' if rng.random() < config.partial_fraction else 'full']
            else:
                chosen = list(views)
            for view in chosen:
                points, labels, *estimated = make_view(dense_points, dense_labels, num_points,
                                                       view == 'partial', rng, rotate=config.random_rotation,
                                                       normals=normals)
                samples.append((points, labels, qualified_name(name), view == 'partial', *estimated))
    return _stack(samples)


def concatenate(sets) -> CloudSet:
    """Join several sets into one."""
    sets = [s for s in sets if len(s)]
    normals = None if any(s.normals is None for s in sets) else np.concatenate([s.normals for s in sets])
    return CloudSet(np.concatenate([s.points for s in sets]), np.concatenate([s.labels for s in sets]),
                    sum((s.names for s in sets), []), np.concatenate([s.partial for s in sets]), normals)


def training_set(config: DataConfig, num_points: int, normals: bool = False) -> CloudSet:
    """Procedural training objects plus augmented copies of the real training meshes (ContactDB, YCB)."""
    return concatenate([procedural_set(config, 'train', config.procedural_train, num_points, normals=normals),
                        real_set(config, config.real_train + config.ycb_train, config.real_variants,
                                 num_points, 'train', normals=normals)])


class AugmentedLoader:
    """Endless shuffled batches with fresh SO(3) rotation, scale jitter and point jitter per draw."""

    def __init__(self, clouds: CloudSet, batch_size: int, seed: int, rotate: bool = True):
        """Draw from ``clouds`` with a generator seeded by ``seed``."""
        self.clouds = clouds
        self.batch_size = batch_size
        self.rotate = rotate
        self.rng = np.random.default_rng(seed)

    def __iter__(self):
        """Yield (inputs, labels) tensors of shape (B, N, 3 or 6: points[, normals]) and (B, N)."""
        from scipy.spatial.transform import Rotation
        while True:
            index = self.rng.choice(len(self.clouds), self.batch_size, replace=False)
            points = self.clouds.points[index].copy()
            normals = None if self.clouds.normals is None else self.clouds.normals[index].copy()
            if self.rotate:
                rotations = Rotation.random(self.batch_size, random_state=self.rng).as_matrix()
                points = np.einsum('bij,bnj->bni', rotations, points)
                normals = None if normals is None else np.einsum('bij,bnj->bni', rotations, normals)
            stretch = self.rng.uniform(0.85, 1.0, size=(self.batch_size, 1, 3))  # anisotropic size change
            points *= stretch
            points += self.rng.normal(scale=0.005, size=points.shape)
            if normals is not None:   # normals of a stretched surface: the inverse stretch, renormalized
                normals /= stretch
                normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
                points = np.concatenate([points, normals], axis=-1)
            yield (torch.as_tensor(points, dtype=torch.float32),
                   torch.as_tensor(self.clouds.labels[index], dtype=torch.int64))
