"""HandModel: FK against MuJoCo, pose conversions, masking, surface points, errors."""
import mujoco
import numpy as np
import pytest
import torch
import trimesh

from mesh_distance import mesh_distance, signed_mesh_distance

from dexgrasp_hands import objects
from dexgrasp_hands.hand_model import HandInputError, HandModel
from dexgrasp_hands.hand_specs import HAND_NAMES, hand_spec, POSE_DIM, UnknownHand, VIRTUAL_JOINTS
from dexgrasp_hands.mujoco_hand import compile_hand

EXPECTED_DOF = {'ezgripper': 4, 'barrett': 8, 'robotiq_3finger': 11, 'allegro': 16, 'shadowhand': 24}


@pytest.fixture(scope='module', params=HAND_NAMES)
def model(request):
    return HandModel(request.param, dtype=torch.float64)


def _random_configs(model, batch, seed=0):
    generator = torch.Generator().manual_seed(seed)
    translation = torch.rand(batch, 3, generator=generator, dtype=torch.float64) - 0.5
    euler = (torch.rand(batch, 3, generator=generator, dtype=torch.float64) - 0.5) * 2 * np.pi
    return torch.cat([translation, euler, model.random_theta(batch, generator)], dim=1)


def test_class_ids_and_dof_follow_the_paper(model):
    assert HAND_NAMES.index(model.name) == model.class_id
    assert model.dof == EXPECTED_DOF[model.name]
    assert (model.lower < model.upper).all()


def test_fk_agrees_with_mujoco(model):
    mj_model = compile_hand(model.name)
    data = mujoco.MjData(mj_model)
    configs = _random_configs(model, 8)
    transforms = model.link_transforms(configs).numpy()
    names = list(VIRTUAL_JOINTS) + model.joint_names
    worst = 0.0
    for b, config in enumerate(configs.numpy()):
        for name, value in zip(names, config):
            data.qpos[mj_model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(mj_model, data)
        for i, link in enumerate(model.collision_links):
            body = mj_model.body(link).id
            worst = max(worst, np.abs(transforms[b, i, :3, 3] - data.xpos[body]).max(),
                        np.abs(transforms[b, i, :3, :3] - data.xmat[body].reshape(3, 3)).max())
    assert worst < 1e-5


def test_pose_config_round_trip(model):
    configs = _random_configs(model, 16, seed=1)
    rotation, translation, theta = model.pose_from_config(configs)
    again = model.config_from_pose(rotation, translation, theta)
    rotation_again, _, _ = model.pose_from_config(again)
    assert torch.allclose(rotation, rotation_again, atol=1e-9)
    assert torch.allclose(model.link_transforms(configs), model.link_transforms(again), atol=1e-9)


def test_canonical_h_round_trip_is_exact(model):
    rotation, translation, theta = model.pose_from_config(_random_configs(model, 16, seed=2))
    h = model.canonical_h(rotation, translation, theta)
    rotation_back, translation_back, theta_back = model.pose_from_canonical_h(h, rotation)
    assert torch.allclose(translation_back, translation, atol=1e-12)
    assert torch.equal(theta_back, theta)


def test_padding_is_masked(model):
    _, translation, theta = model.pose_from_config(_random_configs(model, 4, seed=3))
    h = model.h_from_pose(translation, theta)
    assert h.shape == (4, POSE_DIM)
    assert model.mask.sum() == 3 + model.dof
    assert torch.all(h[:, model.mask == 0] == 0)
    h_noise = h + (1 - model.mask) * 123.0       # garbage in padded slots is ignored
    assert torch.equal(model.pose_from_h(h_noise)[1], theta)


def test_surface_points_lie_on_the_meshes(model):
    config = _random_configs(model, 1, seed=4)
    cloud = model.surface_cloud(config)
    points = cloud.points[0].numpy()
    posed = trimesh.util.concatenate([mesh for mesh, _ in model.posed_meshes(config)])
    assert mesh_distance(posed, points).max() < 2e-5   # float32 in Open3D
    assert torch.allclose(cloud.normals.norm(dim=-1), torch.ones(1, len(points), dtype=torch.float64))


def test_every_finger_has_points_and_pads(model):
    labels = set(model.surface_finger_labels.tolist())
    assert labels == set(range(len(model.spec.finger_names)))
    pad_labels = set(model.surface_finger_labels[model.pad_index()].tolist())
    assert pad_labels == set(range(1, len(model.spec.finger_names)))


def test_signed_distance_matches_exact_mesh_distance(model):
    config = _random_configs(model, 1, seed=5)
    cloud = model.surface_cloud(config)
    near = torch.cat([cloud.points + 0.003 * cloud.normals, cloud.points - 0.002 * cloud.normals], dim=1)
    exact = np.min([signed_mesh_distance(mesh, near[0].numpy()) for mesh, _ in model.posed_meshes(config)],
                   axis=0)
    grid = model.signed_distance_to_hand(near, config)[0].detach().numpy()
    assert np.abs(grid - exact).mean() < 0.5e-3
    assert (np.sign(grid) == np.sign(exact)).mean() > 0.97


def test_fk_is_differentiable(model):
    config = _random_configs(model, 2, seed=6).requires_grad_(True)
    model.surface_cloud(config).points.sum().backward()
    assert torch.isfinite(config.grad).all() and config.grad.abs().sum() > 0


def test_bad_inputs_say_what_is_wrong():
    model = HandModel('allegro')
    with pytest.raises(UnknownHand, match='unknown hand .*expected one of'):
        hand_spec('robotiq_2f')
    with pytest.raises(HandInputError, match=r'shape \(2, 10\); expected \(B, 22\)'):
        model.link_transforms(torch.zeros(2, 10))
    with pytest.raises(HandInputError, match='NaN'):
        model.link_transforms(torch.full((1, 22), float('nan')))
    with pytest.raises(HandInputError, match='theta has shape'):
        model.h_from_pose(torch.zeros(1, 3), torch.zeros(1, 24))


def test_surface_sampling_is_deterministic():
    first, second = HandModel('barrett', seed=7), HandModel('barrett', seed=7)
    assert torch.equal(first.surface_points_local, second.surface_points_local)


def test_penetration_depth_is_zero_apart_and_large_when_overlapping():
    model = HandModel('allegro')
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    object_sdf = objects.object_sdf(sphere)
    object_points = torch.as_tensor(objects.sample_object_cloud(sphere, 512).points).unsqueeze(0)
    apart = torch.zeros(1, 6 + model.dof)
    apart[0, 0] = 0.5
    overlapping = torch.zeros(1, 6 + model.dof)     # the palm through the sphere's centre
    depth = model.penetration_depth(torch.cat([apart, overlapping]), object_sdf, object_points)
    assert depth[0] == 0
    assert depth[1] > 0.01


def test_object_sdf_matches_a_sphere():
    sdf = objects.object_sdf(trimesh.creation.icosphere(subdivisions=4, radius=0.05))
    near_surface = torch.tensor([[[0.045, 0.0, 0.0], [0.07, 0.0, 0.0], [0.0, 0.2, 0.0]]])
    assert torch.allclose(sdf.signed_distance(near_surface), torch.tensor([[-0.005, 0.02, 0.15]]), atol=1e-3)
    # At the centre the distance field has a kink that trilinear interpolation rounds off by a few mm.
    assert -0.05 < sdf.signed_distance(torch.zeros(1, 1, 3)).item() < -0.045
