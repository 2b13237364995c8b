"""Contact-aware refinement (paper Sec. 3.3): one gradient step on h = (t, theta) toward a goal pose.

For every hand surface point within ``contact_distance_m`` (5 mm) of the object, the goal is the point moved
along the object's normal onto the surface and ``press_depth_m`` beyond it, so that the position controller,
aiming at the refined pose, squeezes the object instead of merely touching it. The loss is the squared
distance of those points to their goals; h takes a single gradient step through HandModel's differentiable
FK. The step is the gradient with one length for its translation part and one for its joint part, both
chosen as the exact minimiser of the linearised loss (a block Cauchy step): a single length would be set by
the translation, which every point pulls on, and leave the fingers where they are. So "one step" means the
same thing for a 2-finger gripper and a 24-joint hand. The base rotation is not part of h and stays.
"""
from dataclasses import dataclass

import numpy as np
import torch

from dexgrasp_hands.hand_model import HandModel

from .object_geometry import ObjectGeometry
from .params import RefinementSettings

_FINITE_DIFFERENCE = 1e-4    # along the unit gradient, in the units of h (m and rad): well inside linearity


@dataclass
class Refinement:
    """Refined configurations (B, 6 + dof) and how many hand points took part per grasp."""

    config: np.ndarray
    active_points: np.ndarray
    loss_before: np.ndarray
    loss_after: np.ndarray


def _blocks(hand_model: HandModel) -> list:
    """Masks of the two blocks of h = (t, theta) in the config (the base rotation is not part of h)."""
    translation = torch.zeros(6 + hand_model.dof, dtype=hand_model.dtype)
    translation[:3] = 1.0
    joints = torch.zeros(6 + hand_model.dof, dtype=hand_model.dtype)
    joints[6:] = 1.0
    return [translation, joints]


def _goals(hand_model, config, geometry: ObjectGeometry, settings: RefinementSettings) -> tuple:
    cloud = hand_model.surface_cloud(config)
    points = cloud.points.detach().cpu().numpy().astype(np.float64)
    nearest, normals = geometry.nearest_surface(points)
    distance = ((points - nearest) * normals).sum(-1)          # point-to-plane: exact on flat patches
    active = np.abs(distance) <= settings.contact_distance_m
    # Fingers are driven beyond the surface so the controller squeezes; the palm only onto it, since the
    # stiffly held base would otherwise shove the object.
    on_finger = cloud.finger_labels.cpu().numpy() > 0
    press = np.where(on_finger, settings.press_depth_m, 0.0)
    goals = points - normals * (distance + press)[..., None]
    return (torch.as_tensor(goals, dtype=hand_model.dtype), torch.as_tensor(active, dtype=hand_model.dtype))


def _loss(hand_model, config, goals, active) -> torch.Tensor:
    points = hand_model.surface_cloud(config).points
    return 0.5 * (((points - goals) ** 2).sum(-1) * active).sum(-1)     # (B,)


def _directional_jacobians(hand_model, config, directions, active) -> list:
    """J u (B, N, 3) on the active points for each unit direction u (B, C), by a central difference."""
    products = []
    for direction in directions:
        ahead = hand_model.surface_cloud(config + _FINITE_DIFFERENCE * direction).points
        behind = hand_model.surface_cloud(config - _FINITE_DIFFERENCE * direction).points
        products.append((ahead - behind) / (2 * _FINITE_DIFFERENCE) * active[..., None])
    return products


def _subspace_step(gradient, blocks, hand_model, config, active) -> torch.Tensor:
    """Minimise the linearised loss over the span of the gradient's t and theta parts (B, C)."""
    parts = [gradient * block for block in blocks]
    norms = torch.stack([part.norm(dim=1) for part in parts], dim=1)                 # (B, 2)
    directions = [part / norm.clamp(min=1e-12).unsqueeze(1) for part, norm in zip(parts, norms.T)]
    products = _directional_jacobians(hand_model, config, directions, active)
    gram = torch.stack([torch.stack([(a * b).sum(dim=(1, 2)) for b in products], -1) for a in products], -2)
    gram = gram + 1e-12 * torch.eye(2, dtype=gram.dtype)
    lengths = torch.linalg.solve(gram, norms.unsqueeze(-1)).squeeze(-1).clamp(min=0.0)  # (B, 2)
    return sum(length.unsqueeze(1) * direction for length, direction in zip(lengths.T, directions))


def _bounded(step: torch.Tensor, settings: RefinementSettings) -> torch.Tensor:
    step = step.clone()
    step[:, :3] = step[:, :3].clamp(-settings.max_translation_step_m, settings.max_translation_step_m)
    step[:, 6:] = step[:, 6:].clamp(-settings.max_joint_step_rad, settings.max_joint_step_rad)
    return step


def refine_grasps(hand_model: HandModel, config: np.ndarray, geometry: ObjectGeometry,
                  settings: RefinementSettings) -> Refinement:
    """Refine a batch of configurations (B, 6 + dof); grasps with no point near the object stay put."""
    config_t = torch.as_tensor(config, dtype=hand_model.dtype).requires_grad_(True)
    goals, active = _goals(hand_model, config_t.detach(), geometry, settings)
    loss = _loss(hand_model, config_t, goals, active)
    gradient, = torch.autograd.grad(loss.sum(), config_t)
    with torch.no_grad():
        step = _subspace_step(gradient, _blocks(hand_model), hand_model, config_t.detach(), active)
        step = _bounded(step, settings)
        step = torch.where(active.sum(1, keepdim=True) > 0, step, torch.zeros_like(step))
        refined = config_t.detach() - step
        refined[:, 6:] = hand_model.clamp_theta(refined[:, 6:])
        loss_after = _loss(hand_model, refined, goals, active)
    return Refinement(refined.cpu().numpy().astype(np.float64), active.sum(1).cpu().numpy().astype(int),
                      loss.detach().cpu().numpy(), loss_after.cpu().numpy())
