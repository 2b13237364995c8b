"""Pose normalizer: translation box and per-hand joint limits to [-1, 1]; part of every checkpoint."""
import torch
from torch import nn

from dexgrasp_hands.hand_specs import HAND_NAMES, POSE_DIM

_MIN_TRANSLATION_HALF_RANGE_M = 0.02
_TRANSLATION_MARGIN = 1.1


class PoseNormalizer(nn.Module):
    """Maps h = (t, theta, 0...) in metres/radians to [-1, 1] per entry; buffers travel in the state_dict.

    ``t``: (t - centre) / half_range, the box fitted to the training translations (10 % margin).
    ``theta``: the hand's joint limits to [-1, 1] (``HandModel.normalize_theta``); padded entries stay 0.
    """

    def __init__(self):
        """Identity translation box and empty joint tables; fill with ``fit``/``load_state_dict``."""
        super().__init__()
        n_hands, n_joints = len(HAND_NAMES), POSE_DIM - 3
        self.register_buffer('translation_centre', torch.zeros(3))
        self.register_buffer('translation_half_range', torch.ones(3))
        self.register_buffer('joint_lower', torch.zeros(n_hands, n_joints))
        self.register_buffer('joint_upper', torch.ones(n_hands, n_joints))
        self.register_buffer('joint_mask', torch.zeros(n_hands, POSE_DIM))

    def set_hand(self, class_id: int, lower: torch.Tensor, upper: torch.Tensor, mask: torch.Tensor) -> None:
        """Record one hand's joint limits (dof,) and its mask (27,)."""
        dof = len(lower)
        self.joint_lower[class_id, :dof] = lower.to(self.joint_lower)
        self.joint_upper[class_id, :dof] = upper.to(self.joint_upper)
        self.joint_mask[class_id] = mask.to(self.joint_mask)

    def fit_translation(self, translations: torch.Tensor) -> None:
        """Fit the translation box to training translations (N, 3), metres."""
        low, high = translations.amin(0), translations.amax(0)
        self.translation_centre.copy_((low + high) / 2)
        half = ((high - low) / 2 * _TRANSLATION_MARGIN).clamp(min=_MIN_TRANSLATION_HALF_RANGE_M)
        self.translation_half_range.copy_(half)

    def _tables(self, hand_class: torch.Tensor):
        centre = torch.cat([self.translation_centre.expand(len(hand_class), 3),
                            (self.joint_lower[hand_class] + self.joint_upper[hand_class]) / 2], dim=1)
        half = torch.cat([self.translation_half_range.expand(len(hand_class), 3),
                          (self.joint_upper[hand_class] - self.joint_lower[hand_class]) / 2], dim=1)
        mask = self.joint_mask[hand_class]
        return centre, torch.where(mask > 0, half, torch.ones_like(half)), mask

    def normalize(self, h: torch.Tensor, hand_class: torch.Tensor) -> torch.Tensor:
        """Return h (B, 27) in [-1, 1] per real entry, 0 in padded entries."""
        centre, half, mask = self._tables(hand_class)
        return (h - centre) / half * mask

    def denormalize(self, x: torch.Tensor, hand_class: torch.Tensor) -> torch.Tensor:
        """Inverse of ``normalize`` (padded entries come back 0)."""
        centre, half, mask = self._tables(hand_class)
        return (x * half + centre) * mask

    def clamp(self, h: torch.Tensor, hand_class: torch.Tensor) -> torch.Tensor:
        """Clamp the joint angles of h (B, 27) to the hand's limits."""
        lower = torch.cat([h[:, :3], self.joint_lower[hand_class]], dim=1)
        upper = torch.cat([h[:, :3], self.joint_upper[hand_class]], dim=1)
        return torch.maximum(torch.minimum(h, upper), lower) * self.joint_mask[hand_class]
