"""The energy terms are zero where they should be and grow where they should."""
from dataclasses import replace
import math

import pytest
import torch

from dexgrasp_dataset.config import SynthesisConfig
from dexgrasp_dataset.energy import force_closure_energy, GraspEnergy, joint_limit_energy, \
    self_penetration_energy
from dexgrasp_dataset.synthesis import cached_hand_model

SPHERE_RADIUS_M = 0.04                                                 # as in conftest.py


def _ring_contacts(n: int, radius: float = SPHERE_RADIUS_M):
    angles = torch.arange(n) * 2 * math.pi / n
    points = torch.stack([radius * torch.cos(angles), radius * torch.sin(angles), torch.zeros(n)], dim=-1)
    return points[None], -points[None] / radius


def test_force_closure_is_zero_for_opposed_contacts_and_positive_for_one_sided():
    points, inward = _ring_contacts(4)
    assert force_closure_energy(points, inward).item() == pytest.approx(0.0, abs=1e-6)
    one_sided_points, one_sided_normals = points[:, :1].repeat(1, 4, 1), inward[:, :1].repeat(1, 4, 1)
    assert force_closure_energy(one_sided_points, one_sided_normals).item() == pytest.approx(4.0, rel=1e-5)


def test_contacts_on_the_sphere_surface_have_zero_distance(sphere_field):
    on_surface = sphere_field.points[None, ::100]
    distance, normals = sphere_field.nearest(on_surface)
    assert distance.abs().max().item() < 1e-4                         # float32 cdist
    radial = on_surface / on_surface.norm(dim=-1, keepdim=True)
    assert (normals * radial).sum(-1).min().item() > 0.95            # outward normals
    lifted = on_surface * (1 + 0.01 / SPHERE_RADIUS_M)                 # 1 cm outside
    assert sphere_field.nearest(lifted)[0].mean().item() == pytest.approx(0.01, abs=0.002)


def test_object_signed_distance_is_negative_inside_and_near_zero_on_the_surface(sphere_field):
    queries = torch.tensor([[[0.0, 0.0, 0.0], [SPHERE_RADIUS_M, 0.0, 0.0], [0.0, 0.08, 0.0], [0.3, 0, 0]]])
    sdf = sphere_field.signed_distance(queries)[0]
    assert sdf[0].item() == pytest.approx(-SPHERE_RADIUS_M, abs=0.006)  # trilinear, 4.5 mm cells
    assert abs(sdf[1].item()) < 0.003
    assert sdf[2].item() == pytest.approx(0.04, abs=0.003)
    assert sdf[3].item() > 0.2                                          # beyond the grid: still outside


def test_joint_limit_and_self_penetration_terms():
    lower, upper = torch.zeros(3), torch.ones(3)
    assert joint_limit_energy(torch.tensor([[0.0, 0.5, 1.0]]), lower, upper).item() == 0.0
    assert joint_limit_energy(torch.tensor([[-0.2, 0.5, 1.3]]), lower, upper).item() == pytest.approx(0.5)
    points = torch.tensor([[[0.0, 0, 0], [0.1, 0, 0], [0.1, 0.002, 0]]])
    different_fingers = torch.tensor([[0.0, 1, 1], [1, 0, 0], [1, 0, 0]])
    assert self_penetration_energy(points, different_fingers, 0.005).item() == 0.0
    all_pairs = 1 - torch.eye(3)
    assert self_penetration_energy(points, all_pairs, 0.005).item() == pytest.approx(0.003, abs=1e-6)


def test_hand_far_from_the_object_has_no_penetration(sphere_field):
    hand = cached_hand_model('barrett', 1024)
    energy = GraspEnergy(hand, sphere_field, SynthesisConfig())
    config = torch.zeros(2, 6 + hand.dof)
    config[:, 0] = 0.5                                                  # half a metre away
    terms = energy(config, torch.zeros(2, 4, dtype=torch.long))
    assert terms.object_in_hand.abs().max().item() == 0.0
    assert terms.hand_in_object.abs().max().item() == 0.0
    assert terms.joint_limits.abs().max().item() == 0.0
    assert terms.distance.min().item() > 4 * 0.3


@pytest.mark.parametrize('hand', ['ezgripper', 'barrett', 'robotiq_3finger', 'allegro', 'shadowhand'])
def test_hand_in_object_points_cover_every_link(hand, sphere_field):
    # The 'leading' subset left Barrett's and Robotiq-3F's last finger links out of this term (1023 surface
    # points, stride 1, first 512 kept): those links sank 1-3 cm into large objects unpenalized.
    hand_model = cached_hand_model(hand, 1024)
    energy = GraspEnergy(hand_model, sphere_field, SynthesisConfig())
    links = hand_model.surface_link_index
    tested = torch.bincount(links[energy.hand_point_index], minlength=len(hand_model.collision_links))
    share = torch.bincount(links, minlength=len(hand_model.collision_links)) * len(energy.hand_point_index)
    share = share / len(links)
    assert (tested >= torch.floor(share) - 1).all() and (tested > 0).all(), hand_model.collision_links


def test_configs_written_before_the_hand_point_subset_keep_their_meaning():
    config = SynthesisConfig()
    old = config.to_dict()
    del old['hand_point_subset']
    assert SynthesisConfig.from_dict(old).hand_point_subset == 'leading'
    assert SynthesisConfig.from_dict(old).tag() == replace(config, hand_point_subset='leading').tag()
    assert config.tag() != replace(config, hand_point_subset='leading').tag()
    assert SynthesisConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match='hand point subset'):
        SynthesisConfig(hand_point_subset='random')


def test_palm_clearance_penalizes_only_the_palm_near_the_object(sphere_field):
    hand = cached_hand_model('ezgripper', 1024)
    clearance = 0.01
    energy = GraspEnergy(hand, sphere_field, SynthesisConfig(palm_clearance_m=clearance))
    n_palm = int(energy.palm_point_mask.sum())
    assert 0 < n_palm < len(energy.hand_point_index)                  # the palm's points, not the fingers'
    config = torch.zeros(2, 6 + hand.dof)
    config[0, 0] = 0.5                                                  # far away: nothing to pay
    terms = energy(config, torch.zeros(2, 4, dtype=torch.long))         # [1]: the hand base in the sphere
    assert terms.palm_clearance[0].item() == 0.0
    assert 0.0 < terms.palm_clearance[1].item() <= clearance * n_palm + 1e-9
    off = GraspEnergy(hand, sphere_field, SynthesisConfig())(config, torch.zeros(2, 4, dtype=torch.long))
    assert off.palm_clearance.abs().max().item() == 0.0                 # 0 m: no term, the old energy
    assert torch.allclose(off.total, terms.total - energy.weights.hand_in_object * terms.palm_clearance)


def test_configs_written_before_the_palm_clearance_keep_their_tags():
    config = SynthesisConfig()
    assert 'palm_clearance_m' not in config.to_dict()                  # so every older tag stays as it was
    assert SynthesisConfig.from_dict(config.to_dict()).palm_clearance_m == 0.0
    cleared = replace(config, palm_clearance_m=0.01)
    assert cleared.tag() != config.tag() and SynthesisConfig.from_dict(cleared.to_dict()) == cleared
    with pytest.raises(ValueError, match='palm clearance'):
        SynthesisConfig(palm_clearance_m=-0.01)
