"""The DFC / DexGraspNet grasp energy, batched over candidates (torch, differentiable in the configuration).

``E = E_fc + w_dis E_dis + w_oh E_object_in_hand + w_ho (E_hand_in_object + E_palm_clearance) + w_spen E_spen
+ w_j E_joints``

* ``E_fc`` (Liu et al. 2021, as DexGraspNet writes it): with contact points x_i and unit inward normals
  n_i, ``|| G n ||`` where ``G = [I ... I; [x_1]x ... [x_n]x]`` (6 x 3n): zero when unit normal forces
  can balance, i.e. the net force and torque of unit pushes along the normals vanish.
* ``E_dis``: sum over contacts of their distance to the object surface.
* ``E_object_in_hand``: sum of depths of object surface points inside the hand (hand link SDF grids).
* ``E_hand_in_object``: sum of depths of hand surface points inside the object (object SDF grid).
* ``E_palm_clearance``: sum of ``clamp(clearance - d, 0, clearance)`` over the palm's points among those
  hand points (``SynthesisConfig.palm_clearance_m``; weighted as ``E_hand_in_object``; zero at clearance 0).
* ``E_spen``: sum of ``relu(margin - d)`` over point pairs of different fingers (a sparse subset per link).
* ``E_joints``: sum of the joint angles' excess over the URDF limits.
"""
from dataclasses import dataclass

import torch

from .config import EnergyWeights, SynthesisConfig
from .object_field import ObjectField


@dataclass
class EnergyTerms:
    """Per-candidate energy terms (B,) and their weighted sum."""

    total: torch.Tensor
    fc: torch.Tensor
    distance: torch.Tensor
    object_in_hand: torch.Tensor
    hand_in_object: torch.Tensor
    self_penetration: torch.Tensor
    joint_limits: torch.Tensor
    palm_clearance: torch.Tensor

    def as_numpy(self) -> dict:
        """Return the terms as detached numpy arrays."""
        return {key: value.detach().cpu().numpy() for key, value in self.__dict__.items()}


def force_closure_energy(contact_points: torch.Tensor, contact_normals: torch.Tensor) -> torch.Tensor:
    """``|| G n ||`` (B,) of contacts (B, n, 3) with inward unit normals (B, n, 3), object frame."""
    force = contact_normals.sum(dim=1)
    torque = torch.cross(contact_points, contact_normals, dim=-1).sum(dim=1)
    return torch.cat([force, torque], dim=-1).norm(dim=-1)


def joint_limit_energy(theta: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """Sum (B,) of radians beyond the limits."""
    return ((theta - upper).clamp(min=0) + (lower - theta).clamp(min=0)).sum(dim=-1)


def self_penetration_energy(points: torch.Tensor, pair_mask: torch.Tensor, margin: float) -> torch.Tensor:
    """Sum (B,) of ``relu(margin - d)`` over point pairs (B, K, 3) allowed by ``pair_mask`` (K, K)."""
    distance = torch.cdist(points, points)
    return ((margin - distance).clamp(min=0) * pair_mask).sum(dim=(1, 2)) / 2


def hand_point_index(n_surface: int, config: SynthesisConfig) -> torch.Tensor:
    """Return the indices of the surface points tested against the object (``hand_point_subset``)."""
    n = min(config.n_hand_points, n_surface)
    if config.hand_point_subset == 'leading':
        step = max(1, n_surface // config.n_hand_points)
        return torch.arange(0, n_surface, step)[:config.n_hand_points]
    return torch.arange(n) * n_surface // n


class GraspEnergy:
    """The energy of one hand on one object; ``__call__(config, contact_index) -> EnergyTerms``."""

    def __init__(self, hand_model, object_field: ObjectField, config: SynthesisConfig = SynthesisConfig()):
        """Precompute the hand's sparse self-penetration points and their finger pair mask."""
        self.hand = hand_model
        self.object = object_field
        self.config = config
        self.weights: EnergyWeights = config.weights
        self.candidate_index = hand_model.pad_index(config.grasp_mode)
        self.n_candidates = len(self.candidate_index)
        labels = hand_model.surface_finger_labels
        links = hand_model.surface_link_index
        chosen = []
        for link in torch.unique(links):
            members = (links == link).nonzero().squeeze(1)
            if int(labels[members[0]]) > 0:
                chosen.append(members[:config.self_penetration_points_per_link])
        self.spen_index = torch.cat(chosen) if chosen else torch.zeros(0, dtype=torch.long)
        spen_labels = labels[self.spen_index]
        self.spen_mask = (spen_labels[:, None] != spen_labels[None, :]).to(hand_model.dtype)
        self.hand_point_index = hand_point_index(hand_model.surface_points_local.shape[0], config)
        # which of those points lie on the palm (finger label 0): the palm-clearance term's points
        self.palm_point_mask = (labels[self.hand_point_index] == 0).to(hand_model.dtype)

    def palm_clearance_energy(self, hand_distance: torch.Tensor) -> torch.Tensor:
        """``E_palm_clearance`` (B,) from the signed distances (B, P) of the hand points to the object."""
        clearance = self.config.palm_clearance_m
        if clearance == 0.0:                          # off (every shipped config): nothing on the hot path
            return hand_distance.new_zeros(hand_distance.shape[0])
        # capped at the clearance: the depth inside the object is E_hand_in_object's already
        return ((clearance - hand_distance).clamp(0.0, clearance) * self.palm_point_mask).sum(dim=-1)

    def contact_points(self, surface_points: torch.Tensor, contact_index: torch.Tensor) -> torch.Tensor:
        """Return the contact points (B, n, 3) picked by ``contact_index`` (B, n) among the candidates."""
        candidates = surface_points[:, self.candidate_index]
        return torch.gather(candidates, 1, contact_index.unsqueeze(-1).expand(-1, -1, 3))

    def __call__(self, config: torch.Tensor, contact_index: torch.Tensor) -> EnergyTerms:
        """Energy terms of configurations (B, 6 + dof) with contact indices (B, n) into the candidates."""
        cloud = self.hand.surface_cloud(config)
        contacts = self.contact_points(cloud.points, contact_index)
        distance, outward = self.object.nearest(contacts)
        e_dis = distance.sum(dim=-1)
        e_fc = force_closure_energy(contacts, -outward)
        object_points = self.object.penetration_points.expand(config.shape[0], -1, -1)
        e_oh = (-self.hand.signed_distance_to_hand(object_points, config)).clamp(min=0).sum(dim=-1)
        hand_points = cloud.points[:, self.hand_point_index]
        hand_distance = self.object.signed_distance(hand_points)
        e_ho = (-hand_distance).clamp(min=0).sum(dim=-1)
        e_palm = self.palm_clearance_energy(hand_distance)
        e_spen = self_penetration_energy(cloud.points[:, self.spen_index], self.spen_mask,
                                         self.config.self_penetration_margin_m)
        e_joints = joint_limit_energy(config[:, 6:], self.hand.lower, self.hand.upper)
        w = self.weights
        e_hand = e_ho + e_palm                       # the palm clearance is weighted as hand-in-object
        total = (w.fc * e_fc + w.distance * e_dis + w.object_in_hand * e_oh + w.hand_in_object * e_hand
                 + w.self_penetration * e_spen + w.joint_limits * e_joints)
        return EnergyTerms(total, e_fc, e_dis, e_oh, e_ho, e_spen, e_joints, e_palm)
