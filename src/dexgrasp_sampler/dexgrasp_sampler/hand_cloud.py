"""The hand cloud condition: a fixed FPS subset of each hand's labelled surface, posed by batched FK at h_t.

Cheap on a CPU by design: ``hand_points`` (64 by default) points per hand, chosen once by farthest-point
sampling (fpsample) on the hand at its rest configuration and stored in FPS order (the first S are the
set-abstraction centroids); at each denoising step one batched FK per hand in the batch poses them.
"""
from dataclasses import dataclass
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


@dataclass(frozen=True)
class HandSubset:
    """One hand's fixed point subset, stored so that posing it needs only the FK of its links."""

    index: torch.Tensor           # (K,) into the hand's surface points
    labels: torch.Tensor          # (K,) finger labels scaled to [0, 1]
    frames: torch.Tensor          # (L,) chain frame indices of the links that carry subset points
    slot: torch.Tensor            # (K,) which of those L links carries each point
    local: torch.Tensor           # (K, 3) points in their link's frame


class HandCloudBank:
    """Poses the hand point subsets of any mix of hands: ``points(h, hand_class)`` -> (B, K, 4)."""

    def __init__(self, n_points: int):
        """Build lazily: a hand's model and subset are made when it first appears."""
        self.n_points = n_points
        self._subsets = {}

    def model(self, class_id: int) -> HandModel:
        """Return the HandModel of a class id."""
        return hand_model(HAND_NAMES[class_id])

    def subset(self, class_id: int) -> HandSubset:
        """Return the HandSubset of one hand (FPS over its surface at the rest configuration)."""
        if class_id not in self._subsets:
            model = self.model(class_id)
            rest = torch.zeros(1, 6 + model.dof)
            rest[:, 6:] = model.clamp_theta(torch.zeros(1, model.dof))
            points = model.surface_cloud(rest).points[0].numpy()
            index = torch.as_tensor(fps_order(points, self.n_points))
            labels = model.surface_finger_labels[index].float() / MAX_FINGER_LABEL
            links, slot = model.surface_link_index[index].unique(return_inverse=True)
            names = [model.collision_links[i] for i in links]
            frames = torch.as_tensor(model.chain.get_frame_indices(*names))
            local = model.surface_points_local[index]
            self._subsets[class_id] = HandSubset(index, labels, frames, slot, local)
        return self._subsets[class_id]

    def _posed(self, class_id: int, h: torch.Tensor) -> torch.Tensor:
        """Posed subset points (b, K, 3) of poses h (b, 27) of one hand (identity base rotation)."""
        model, subset = self.model(class_id), self.subset(class_id)
        config = model.config_from_canonical_h(h).to(device=model.device, dtype=model.dtype)
        # FK of every frame in one call, then only the links that carry points (a Python dict per frame
        # in HandModel.link_transforms costs more than the FK itself at these sizes)
        transforms = model.chain.forward_kinematics_tensor(config)[subset.frames][subset.slot]  # (K, b, 4, 4)
        cloud = torch.einsum('kbij,kj->bki', transforms[..., :3, :3], subset.local)
        return cloud + transforms[..., :3, 3].transpose(0, 1)

    @torch.no_grad()
    def points(self, h: torch.Tensor, hand_class: torch.Tensor) -> torch.Tensor:
        """Hand clouds (B, K, 4) (xyz metres, label) of poses h (B, 27) with identity base rotation."""
        classes = hand_class.unique().tolist()
        if len(classes) == 1:                       # sampling: one hand, no scatter
            subset = self.subset(classes[0])
            labels = subset.labels.to(h).expand(len(h), -1).unsqueeze(-1)
            return torch.cat([self._posed(classes[0], h).to(h), labels], dim=-1)
        out = h.new_zeros(h.shape[0], self.n_points, 4)
        for class_id in classes:
            rows = (hand_class == class_id).nonzero().squeeze(1)
            out[rows, :, :3] = self._posed(class_id, h[rows]).to(out)
            out[rows, :, 3] = self.subset(class_id).labels.to(out)
        return out
