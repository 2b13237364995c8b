"""The Functional Discriminator's second half (paper Sec. 3.4): contact region against affordance region.

The grasp whose contact region best matches the affordance region wins.

* Contact region of a grasp: the object points within ``contact_threshold_m`` of the posed hand by
  GenDexGrasp's *aligned distance*, ``D(o, H) = min_h exp(gamma * (1 - <unit(h - o), n_o>)) * |h - o|``:
  a hand point straight out along the object normal counts at its distance, one beside or behind the
  surface counts up to e^(2 gamma) times farther, so points that merely pass by do not count as contact.
* Affordance region: the object points whose affordance score is at least the threshold.
* Score: the Chamfer distance of the two regions (squared distances, Fan et al. 2017, as in the paper);
  the valid grasp with the smallest distance wins.
"""
from dataclasses import dataclass

import numpy as np
import torch


class SelectionError(ValueError):
    """No grasp can be selected; the message says why (no valid grasp, empty affordance region, ...)."""


@dataclass(frozen=True)
class SelectionConfig:
    """Thresholds of the Functional Discriminator."""

    contact_threshold_m: float = 0.01
    aligned_gamma: float = 1.0
    min_contact_points: int = 1


@dataclass
class Selection:
    """Ranking of the candidates: order (best first, only grasps with contact), per-grasp figures."""

    order: np.ndarray                 # indices into the candidates, best first
    chamfer_m2: np.ndarray            # (K,) Chamfer distance in m^2, inf where the grasp has no contact
    contact_points: np.ndarray        # (K,) object points in each grasp's contact region
    contact_masks: np.ndarray         # (K, N) bool, the contact regions
    affordance_mask: np.ndarray       # (N,) bool, the affordance region

    @property
    def best(self) -> int:
        """Index of the chosen grasp."""
        return int(self.order[0])


def aligned_distance(object_points: torch.Tensor, object_normals: torch.Tensor, hand_points: torch.Tensor,
                     gamma: float = 1.0) -> torch.Tensor:
    """Aligned distance (K, N) of every object point to every posed hand (K, M, 3)."""
    offsets = hand_points.unsqueeze(1) - object_points[None, :, None, :]                # (K, N, M, 3)
    distance = offsets.norm(dim=-1).clamp(min=1e-9)
    cosine = (offsets * object_normals[None, :, None, :]).sum(-1) / distance
    return (torch.exp(gamma * (1.0 - cosine)) * distance).amin(dim=-1)


def chamfer_distance_m2(region_a: np.ndarray, region_b: np.ndarray) -> float:
    """Symmetric Chamfer distance with squared Euclidean terms (the paper's d_CD), m^2."""
    squared = ((region_a[:, None, :] - region_b[None, :, :]) ** 2).sum(-1)
    return float(squared.min(axis=1).mean() + squared.min(axis=0).mean())


def contact_regions(object_points: np.ndarray, object_normals: np.ndarray, hand_points: np.ndarray,
                    config: SelectionConfig, chunk: int = 8) -> np.ndarray:
    """Boolean contact masks (K, N) of object points for K posed hand clouds (K, M, 3)."""
    points = torch.as_tensor(object_points, dtype=torch.float32)
    normals = torch.as_tensor(object_normals, dtype=torch.float32)
    hands = torch.as_tensor(hand_points, dtype=torch.float32)
    masks = []
    with torch.no_grad():
        for start in range(0, len(hands), chunk):  # bounded memory: K x N x M distances per chunk
            distance = aligned_distance(points, normals, hands[start:start + chunk], config.aligned_gamma)
            masks.append((distance < config.contact_threshold_m).numpy())
    return np.concatenate(masks) if masks else np.zeros((0, len(object_points)), dtype=bool)


def affordance_region(scores: np.ndarray, threshold: float) -> np.ndarray:
    """Boolean mask of points scoring at least ``threshold``; SelectionError when it is empty."""
    mask = np.asarray(scores) >= threshold
    if not mask.any():
        best = float(np.max(scores)) if len(scores) else float('nan')
        raise SelectionError(f'affordance region is empty: no point scores >= {threshold:.2f} '
                             f'(highest score {best:.2f}); lower the threshold or rephrase the text')
    return mask


def select_functional_grasp(object_points: np.ndarray, object_normals: np.ndarray,
                            affordance_scores: np.ndarray, affordance_threshold: float,
                            hand_points: np.ndarray, config: SelectionConfig = SelectionConfig()
                            ) -> Selection:
    """Rank K valid grasps (posed hand clouds (K, M, 3)) by Chamfer distance, contact to affordance."""
    if len(hand_points) == 0:
        raise SelectionError('no physically valid grasp to choose from')
    affordance_mask = affordance_region(affordance_scores, affordance_threshold)
    affordance_points = object_points[affordance_mask]
    masks = contact_regions(object_points, object_normals, hand_points, config)
    counts = masks.sum(axis=1)
    chamfer = np.full(len(hand_points), np.inf)
    for k in np.flatnonzero(counts >= config.min_contact_points):
        chamfer[k] = chamfer_distance_m2(object_points[masks[k]], affordance_points)
    with_contact = np.flatnonzero(np.isfinite(chamfer))
    if len(with_contact) == 0:
        raise SelectionError(f'none of the {len(hand_points)} valid grasps touches the object: no object '
                             f'point within {config.contact_threshold_m * 1000:.0f} mm (aligned distance)')
    order = with_contact[np.argsort(chamfer[with_contact], kind='stable')]
    return Selection(order, chamfer, counts, masks, affordance_mask)
