"""Functional Discriminator: aligned distance, contact regions, Chamfer ranking and its edge cases."""
import numpy as np
import pytest
import torch
import trimesh

from dexgrasp_hands.objects import sample_object_cloud
from dexgrasp_selector.selection import (aligned_distance, chamfer_distance_m2, contact_regions,
                                         select_functional_grasp, SelectionConfig, SelectionError)


@pytest.fixture(scope='module')
def sphere_cloud():
    return sample_object_cloud(trimesh.creation.icosphere(subdivisions=3, radius=0.05), 1024, seed=0)


def _patch_hand(centre, normal, n=64, lift_m=0.002, radius_m=0.015):
    """Return a flat hand patch hovering ``lift_m`` over the surface point ``centre``."""
    rng = np.random.default_rng(0)
    tangent = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    tangent /= np.linalg.norm(tangent)
    bitangent = np.cross(normal, tangent)
    offsets = rng.uniform(-radius_m, radius_m, size=(n, 2))
    return centre + lift_m * normal + offsets[:, :1] * tangent + offsets[:, 1:] * bitangent


def test_aligned_distance_favours_points_along_the_normal():
    point = torch.zeros(1, 3)
    normal = torch.tensor([[0.0, 0.0, 1.0]])
    along = aligned_distance(point, normal, torch.tensor([[[0.0, 0.0, 0.005]]]))
    beside = aligned_distance(point, normal, torch.tensor([[[0.005, 0.0, 0.0]]]))
    assert along.item() == pytest.approx(0.005, rel=1e-5)
    assert beside.item() == pytest.approx(0.005 * np.e, rel=1e-5)


def test_chamfer_is_zero_for_equal_sets_and_grows_with_offset():
    region = np.random.default_rng(1).normal(size=(50, 3))
    assert chamfer_distance_m2(region, region) == 0
    assert chamfer_distance_m2(region, region + 0.01) > chamfer_distance_m2(region, region + 0.001)


def test_contact_region_is_under_the_hand(sphere_cloud):
    top = np.array([0.0, 0.0, 0.05])
    hand = _patch_hand(top, np.array([0.0, 0.0, 1.0]))[None]
    mask = contact_regions(sphere_cloud.points, sphere_cloud.normals, hand, SelectionConfig())[0]
    assert mask.sum() > 5
    assert (sphere_cloud.points[mask][:, 2] > 0.04).all()


def test_the_grasp_on_the_affordance_region_wins(sphere_cloud):
    scores = (sphere_cloud.points[:, 0] > 0.03).astype(np.float32)        # the +x cap is the affordance
    on_cap = _patch_hand(np.array([0.05, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    opposite = _patch_hand(np.array([-0.05, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))
    selection = select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5,
                                        np.stack([opposite, on_cap]))
    assert selection.best == 1
    assert selection.chamfer_m2[1] < selection.chamfer_m2[0]
    assert list(selection.order) == [1, 0]


def test_edge_cases_say_why(sphere_cloud):
    scores = np.zeros(len(sphere_cloud.points), dtype=np.float32)
    hand = _patch_hand(np.array([0.05, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))[None]
    with pytest.raises(SelectionError, match=r'affordance region is empty.*highest score 0.00'):
        select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5, hand)
    scores[:] = 1.0
    with pytest.raises(SelectionError, match='no physically valid grasp'):
        select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5, np.zeros((0, 64, 3)))
    far = hand + 1.0
    with pytest.raises(SelectionError, match='none of the 1 valid grasps touches the object'):
        select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5, far)
