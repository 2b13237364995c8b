"""Collision guidance (issue 30): it pulls a hand out of a toy object and leaves a free grasp where it is."""
import numpy as np
import pytest
import torch

from dexgrasp_sampler.guidance import (GuidanceConfig, GuidanceConfigError, PenetrationGuidance,
                                       signed_distance_to_cloud)

HAND = 'barrett'
RADIUS_M = 0.04


def sphere_cloud(n: int = 800, radius: float = RADIUS_M):
    """Points on a sphere around the origin (Fibonacci lattice) and their outward normals, (n, 3) each."""
    k = np.arange(n) + 0.5
    polar = np.arccos(1 - 2 * k / n)
    azimuth = np.pi * (1 + 5 ** 0.5) * k
    normals = np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], 1)
    as_tensor = dict(dtype=torch.float32)
    return torch.as_tensor(radius * normals, **as_tensor), torch.as_tensor(normals, **as_tensor)


@pytest.fixture(scope='module')
def model():
    from dexgrasp_sampler.hand_cloud import hand_model
    return hand_model(HAND)


def _rest_h(model, translation) -> torch.Tensor:
    """Return poses (B, 27) at the rest joints, translated by (B, 3)."""
    translation = torch.as_tensor(translation, dtype=torch.float32)
    theta = model.clamp_theta(torch.zeros(len(translation), model.dof))
    return model.h_from_pose(translation, theta)


def _centre_of_hand(model) -> torch.Tensor:
    """Return the rest pose's surface centroid (3,); minus it as translation centres the hand."""
    return model.surface_cloud(torch.cat([torch.zeros(1, 6), _rest_h(model, [[0, 0, 0]])[:, 3:3 + model.dof]],
                                         1)).points[0].mean(0)


def test_signed_distance_is_negative_behind_the_nearest_normal():
    points, normals = sphere_cloud()
    queries = torch.tensor([[[0.0, 0.0, 0.03], [0.0, 0.0, 0.05], [0.0, 0.0, -0.035]]])
    distance, nearest, _ = signed_distance_to_cloud(queries, points, normals)
    assert torch.allclose(nearest[0, 0], points[points[:, 2].argmax()])
    assert distance[0, 0] < 0 and distance[0, 2] < 0 and distance[0, 1] > 0
    assert np.allclose(distance[0].numpy(), [-0.01, 0.01, -0.005], atol=1.5e-3)


@pytest.mark.parametrize('moves', ['translation', 'both'])
def test_refinement_pulls_a_hand_out_of_a_sphere(model, moves):
    points, normals = sphere_cloud()
    centre = _centre_of_hand(model)
    # two poses pushed into the sphere from two sides: 23 and 5.5 mm deep
    h = _rest_h(model, torch.stack([-centre + torch.tensor([0.05, 0.0, 0.0]),
                                    -centre + torch.tensor([0.0, 0.0, -0.04])]))
    config = GuidanceConfig(mode='refine', refine_steps=3, moves=moves)
    guidance = PenetrationGuidance(model, points, normals, config)
    before = guidance.depth(h)
    refined = guidance.refine(h)
    after = guidance.depth(refined)
    assert (before > 0.005).all(), before                      # in: the toy case is a real one
    assert (after < 0.5 * before).all(), (before, after)
    assert (guidance.energy(refined) < 0.2 * guidance.energy(h)).all()
    joints_moved = not torch.equal(refined[:, 3:3 + model.dof], h[:, 3:3 + model.dof])
    assert joints_moved == (moves == 'both')


def test_a_grasp_that_does_not_penetrate_does_not_move(model):
    points, normals = sphere_cloud()
    centre = _centre_of_hand(model)
    h = _rest_h(model, torch.stack([-centre + torch.tensor([0.0, 0.0, 0.25]),
                                    -centre + torch.tensor([0.3, 0.0, 0.0])]))
    guidance = PenetrationGuidance(model, points, normals, GuidanceConfig(mode='guided+refine'))
    assert (guidance.depth(h) == 0).all()
    moved = guidance.refine(guidance.step(h, 0.5))
    assert torch.allclose(moved, h, atol=1e-7, rtol=0)


def test_only_the_penetrating_grasp_of_a_batch_moves(model):
    points, normals = sphere_cloud()
    centre = _centre_of_hand(model)
    h = _rest_h(model, torch.stack([-centre, -centre + torch.tensor([0.0, 0.0, 0.25])]))
    moved = PenetrationGuidance(model, points, normals, GuidanceConfig(mode='refine')).step(h)
    assert not torch.allclose(moved[0], h[0])
    assert torch.allclose(moved[1], h[1], atol=1e-7, rtol=0)
    config = GuidanceConfig(mode='refine')
    step = moved[0, :3] - h[0, :3]
    assert step.norm() <= config.max_translation_m * (1 + 1e-5)        # capped
    assert (moved[0, 3 + model.dof:] == 0).all()                      # padding stays padding


def _policy(model):
    """Return an untrained MultiHandDiffuser whose hands land 2.5-4.5 cm above the sphere's centre."""
    from conftest import tiny_config
    from dexgrasp_sampler.model.normalizer import PoseNormalizer
    from dexgrasp_sampler.policy import MultiHandDiffuser
    torch.manual_seed(0)
    normalizer = PoseNormalizer()
    normalizer.set_hand(model.class_id, model.lower, model.upper, model.mask)
    centre = _centre_of_hand(model)
    offset = torch.tensor([0.0, 0.0, 0.035])
    normalizer.fit_translation(torch.stack([-centre + offset - 0.01, -centre + offset + 0.01]))
    return MultiHandDiffuser(tiny_config(), normalizer).eval()


def test_guided_ddim_sampling_penetrates_less_and_none_is_the_plain_sampler(model):
    points, normals = sphere_cloud(256)
    policy = _policy(model)
    obs = {'object_points': points, 'object_normals': normals, 'hand': HAND, 'num_grasps': 16,
           'steps': 5}

    def sample(**extra):
        return policy.predict(dict(obs, generator=torch.Generator().manual_seed(3), **extra))
    plain, none = sample(), sample(guidance=GuidanceConfig())
    assert torch.equal(plain['h_canonical'], none['h_canonical'])
    guided = sample(guidance=GuidanceConfig(mode='guided', last_steps=3))
    both = sample(guidance=GuidanceConfig(mode='guided+refine', last_steps=3))
    assert torch.equal(plain['rotation'], guided['rotation'])        # same seeds, same rotations

    def depth(out):            # measured on a denser cloud than the guidance's, each grasp in its frame
        judge = PenetrationGuidance(model, *sphere_cloud(), GuidanceConfig(), rotation=out['rotation'])
        return judge.depth(out['h_canonical'])
    plain_depth, guided_depth, both_depth = depth(plain), depth(guided), depth(both)
    assert plain_depth.mean() > 0.01                                 # the toy case penetrates
    # an untrained network undoes part of each correction in the next step; the last one stays
    assert guided_depth.mean() < 0.85 * plain_depth.mean(), (plain_depth.mean(), guided_depth.mean())
    assert both_depth.mean() < 0.5 * plain_depth.mean(), (plain_depth.mean(), both_depth.mean())


def test_guidance_needs_normals_and_valid_settings():
    with pytest.raises(GuidanceConfigError, match='guidance mode'):
        GuidanceConfig(mode='push')
    with pytest.raises(GuidanceConfigError, match='scale'):
        GuidanceConfig(mode='guided', scale=0.0)
    with pytest.raises(GuidanceConfigError, match='last_steps'):
        GuidanceConfig(mode='guided', last_steps=0)
    assert not GuidanceConfig().active and GuidanceConfig(mode='guided+refine').refines


def test_guided_mode_needs_object_normals(model):
    policy = _policy(model)
    points, _ = sphere_cloud(256)
    with pytest.raises(ValueError, match='object_normals'):
        policy.predict({'object_points': points, 'hand': HAND, 'num_grasps': 2, 'steps': 2,
                        'guidance': GuidanceConfig(mode='refine')})


def test_command_line_options_make_the_config_and_refuse_bad_values():
    import argparse

    from dexgrasp_sampler.guidance import add_guidance_arguments, DEFAULT_GUIDANCE, guidance_from_arguments
    parser = argparse.ArgumentParser()
    add_guidance_arguments(parser, DEFAULT_GUIDANCE)
    assert guidance_from_arguments(parser.parse_args([]), DEFAULT_GUIDANCE) == DEFAULT_GUIDANCE
    arguments = ['--guidance', 'refine', '--refine-steps', '5', '--guidance-margin-mm', '1',
                 '--guidance-moves', 'both']
    config = guidance_from_arguments(parser.parse_args(arguments))
    assert (config.mode, config.refine_steps, config.margin_m, config.moves) == ('refine', 5, 0.001, 'both')
    with pytest.raises(GuidanceConfigError, match='scale'):
        guidance_from_arguments(parser.parse_args(['--guidance-scale', '5']))
