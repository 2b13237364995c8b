"""The hand cloud condition: a fixed FPS subset of each hand's labelled surface, posed by batched FK at h_t.

Cheap on a CPU by design: ``hand_points`` (64 by default) points per hand, chosen once by farthest-point
sampling (fpsample) on the hand at its rest configuration and stored in FPS order (the first S are the
set-abstraction centroids); at each denoising step one batched FK per hand in the batch poses them.
"""
from functools import lru_cache

import torch

from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.hand_specs import HAND_NAMES, hand_spec, MAX_FINGER_LABEL

from .model.pointnet import fps_order

_SURFACE_POINTS = 256       # surface samples per hand the subset is drawn from


@lru_cache(maxsize=None)
def hand_model(name: str) -> HandModel:
    """Return one HandModel per hand for this process (CPU, float32; loading costs ~3 s)."""
    return HandModel(hand_spec(name).name, n_surface_points=_SURFACE_POINTS, seed=0)


class HandCloudBank:
    """Poses the hand point subsets of any mix of hands: ``points(h, hand_class)`` -> (B, K, 4)."""

    def __init__(self, n_points: int):
        """Build lazily: a hand's model and subset are made when it first appears."""
        self.n_points = n_points
        self._subsets = {}

    def model(self, class_id: int) -> HandModel:
        """Return the HandModel of a class id."""
        return hand_model(HAND_NAMES[class_id])

    def subset(self, class_id: int):
        """Return (surface indices (K,), finger labels (K,) scaled to [0, 1]) of one hand."""
        if class_id not in self._subsets:
            model = self.model(class_id)
            rest = torch.zeros(1, 6 + model.dof)
            rest[:, 6:] = model.clamp_theta(torch.zeros(1, model.dof))
            points = model.surface_cloud(rest).points[0].numpy()
            index = torch.as_tensor(fps_order(points, self.n_points))
            labels = model.surface_finger_labels[index].float() / MAX_FINGER_LABEL
            self._subsets[class_id] = (index, labels)
        return self._subsets[class_id]

    @torch.no_grad()
    def points(self, h: torch.Tensor, hand_class: torch.Tensor) -> torch.Tensor:
        """Hand clouds (B, K, 4) (xyz metres, label) of poses h (B, 27) with identity base rotation."""
        out = h.new_zeros(h.shape[0], self.n_points, 4)
        for class_id in hand_class.unique().tolist():
            rows = (hand_class == class_id).nonzero().squeeze(1)
            model = self.model(class_id)
            index, labels = self.subset(class_id)
            config = torch.cat([h[rows, :3], h.new_zeros(len(rows), 3), h[rows, 3:3 + model.dof]], dim=1)
            config = config.to(device=model.device, dtype=model.dtype)
            transforms = model.link_transforms(config)[:, model.surface_link_index[index]]   # (b, K, 4, 4)
            cloud = torch.einsum('bkij,kj->bki', transforms[..., :3, :3], model.surface_points_local[index])
            out[rows, :, :3] = (cloud + transforms[..., :3, 3]).to(out)
            out[rows, :, 3] = labels.to(out)
        return out
