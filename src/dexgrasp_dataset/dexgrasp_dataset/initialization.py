"""Starting grasps: the open hand in front of the object's convex hull, palm toward it (after DexGraspNet).

For each candidate a point p on the convex hull is drawn with its outward normal n; the hand's approach
axis (``HandSpec.approach_axis``) is aimed at the object along -n jittered within a cone, turned by a random
angle about that axis, and the hand's grasp point (the centroid of its finger pads in the pre-grasp posture)
is put a random distance back from p. Flexion joints start near the pre-grasp (open) posture, abduction
joints at random spreads. With a straddle depth (``SynthesisConfig.init_straddle_depth_m``) only starts whose
open fingers would pass either side of the object are kept: on a box wider than the hand's opening, most
starts face a side the fingers cannot reach around.

In the scissor grasp mode (HandSpec) the grasp point is the centroid of the fingers' facing flanks, the
scissor joints start fully open, and ``SCISSOR_INIT`` puts the grasp point inside the hull, so that the
object starts between the open fingers and closing the scissor joints pinches it.
"""
import math

import numpy as np
import torch
import trimesh

from .config import DEFAULT_STRADDLE_OVERSAMPLE, InitSettings, STRADDLE_MAX_INSIDE
from .object_field import ObjectField


def _axis_angle_matrix(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (B, 3, 3) about unit axes (B, 3) by angles (B,) (Rodrigues)."""
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    skew = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).view(-1, 3, 3)
    eye = torch.eye(3, dtype=axis.dtype).expand_as(skew)
    s, c = torch.sin(angle)[:, None, None], torch.cos(angle)[:, None, None]
    return eye + s * skew + (1 - c) * skew @ skew


def rotation_aligning(source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Rotations (B, 3, 3) taking unit vector ``source`` (3,) onto unit vectors ``target`` (B, 3)."""
    source = source.expand_as(target)
    axis = torch.cross(source, target, dim=-1)
    sin = axis.norm(dim=-1)
    cos = (source * target).sum(-1)
    other = torch.tensor([0.3, 0.5, 0.8], dtype=target.dtype).expand_as(target)
    fallback = torch.cross(source, other, dim=-1)
    axis = torch.where(sin[:, None] > 1e-6, axis, fallback)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    return _axis_angle_matrix(axis, torch.atan2(sin, cos))


def _scissors_opened(hand_model, theta: torch.Tensor) -> torch.Tensor:
    """Return ``theta`` with the scissor joints at their open limits (the side away from closing)."""
    signs = hand_model.scissor_signs
    open_limit = torch.where(signs < 0, hand_model.upper, hand_model.lower)
    return torch.where(signs != 0, open_limit.expand_as(theta), theta)


def _open_config(hand_model, mode: str = 'flexion') -> torch.Tensor:
    """Return the open (pre-grasp) hand at the origin, unrotated: (1, 6 + dof)."""
    theta = hand_model.pregrasp_theta(hand_model.clamp_theta(torch.zeros(1, hand_model.dof,
                                                                         dtype=hand_model.dtype)))
    if mode == 'scissor':
        theta = _scissors_opened(hand_model, theta)
    return torch.cat([torch.zeros(1, 6, dtype=hand_model.dtype), theta], dim=-1)


def grasp_point(hand_model, mode: str = 'flexion') -> torch.Tensor:
    """Centroid (3,) of the grasp mode's pads in the base frame, open (pre-grasp) posture."""
    return hand_model.contact_candidates(_open_config(hand_model, mode), mode)[0].mean(dim=0).detach()


def approach_axis(hand_model) -> torch.Tensor:
    """Return the direction (3,) the open hand's palm faces, in the base frame (HandSpec's axis)."""
    return hand_model.approach_axis(_open_config(hand_model))[0].detach()


def initial_configs(hand_model, object_field: ObjectField, batch: int, generator: torch.Generator,
                    settings: InitSettings = InitSettings(), mode: str = 'flexion',
                    straddle_depth_m: float = 0.0,
                    straddle_oversample: int = DEFAULT_STRADDLE_OVERSAMPLE) -> torch.Tensor:
    """Return ``batch`` starting configurations (B, 6 + dof), deterministic for the generator's state.

    ``straddle_depth_m`` > 0 (flexion mode): draw ``straddle_oversample`` starts per one returned and keep
    those whose open fingers straddle the object (``straddle_inside_fraction`` at most
    ``STRADDLE_MAX_INSIDE``), in draw order; when too few pass, the least-inside rest fill the batch.
    """
    if straddle_depth_m <= 0.0 or mode != 'flexion':
        return draw_starts(hand_model, object_field, batch, generator, settings, mode)[0]
    configs, push = draw_starts(hand_model, object_field, batch * straddle_oversample, generator, settings,
                                mode)
    inside = straddle_inside_fraction(hand_model, object_field, configs, push + straddle_depth_m)
    passed = inside <= STRADDLE_MAX_INSIDE
    # passing starts first in draw order, then the rest by how few pads would sink in (a stable sort)
    rank = torch.where(passed, torch.zeros_like(inside), 1.0 + inside)
    order = torch.sort(rank, stable=True).indices[:batch]
    return configs[order]


def straddle_inside_fraction(hand_model, object_field: ObjectField, configs: torch.Tensor,
                             push_m: torch.Tensor) -> torch.Tensor:
    """Fraction (B,) of the open hand's pad points inside the object after moving ``push_m`` (B,) forward.

    The hand moves along its approach axis, unchanged otherwise: a start whose fraction is small has the
    object between its open fingers at that depth, one with a large fraction would stop on a face.
    """
    with torch.no_grad():
        pads = hand_model.contact_candidates(configs)
        forward = hand_model.approach_axis(configs) * push_m[:, None]
        return (object_field.signed_distance(pads + forward[:, None]) < 0).to(pads.dtype).mean(dim=1)


def draw_starts(hand_model, object_field: ObjectField, batch: int, generator: torch.Generator,
                settings: InitSettings, mode: str):
    """Return ``batch`` starts (B, 6 + dof) and how far back (B,) from its hull point each grasp point is."""
    dtype = hand_model.dtype
    hull: trimesh.Trimesh = object_field.hull
    hull_seed = int(torch.randint(0, 2 ** 31 - 1, (1,), generator=generator))
    points, faces = trimesh.sample.sample_surface(hull, batch, seed=hull_seed)
    p = torch.as_tensor(np.asarray(points), dtype=dtype)
    n = torch.as_tensor(hull.face_normals[faces], dtype=dtype)

    def uniform(*shape):
        return torch.rand(*shape, generator=generator, dtype=dtype)

    # approach direction: -n tilted by up to the cone angle, about a random perpendicular axis
    perpendicular = torch.cross(n, torch.randn(batch, 3, generator=generator, dtype=dtype), dim=-1)
    perpendicular = perpendicular / perpendicular.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    tilt = _axis_angle_matrix(perpendicular, uniform(batch) * settings.cone_angle_rad)
    approach = torch.einsum('bij,bj->bi', tilt, -n)
    axis = approach_axis(hand_model)
    roll = _axis_angle_matrix(approach, uniform(batch) * 2 * math.pi)
    rotation = roll @ rotation_aligning(axis, approach)
    distance_range = settings.distance_upper_m - settings.distance_lower_m
    distance = settings.distance_lower_m + uniform(batch) * distance_range
    centre = p - approach * distance[:, None]
    translation = centre - torch.einsum('bij,j->bi', rotation, grasp_point(hand_model, mode))
    # joints: open posture plus jitter; abduction joints at random spreads about the middle of their range
    span = hand_model.upper - hand_model.lower
    zero = torch.zeros(batch, hand_model.dof, dtype=dtype)
    opened = hand_model.pregrasp_theta(hand_model.clamp_theta(zero))
    theta = opened + (2 * uniform(batch, hand_model.dof) - 1) * settings.theta_jitter * span
    is_spread = torch.tensor([name in hand_model.spec.abduction_joints for name in hand_model.joint_names])
    middle = (hand_model.lower + hand_model.upper) / 2
    spread = middle + (uniform(batch, hand_model.dof) - 0.5) * settings.spread_fraction * span
    theta = hand_model.clamp_theta(torch.where(is_spread, spread, theta))
    if mode == 'scissor':
        theta = _scissors_opened(hand_model, theta)
    return hand_model.config_from_pose(rotation, translation, theta), distance
