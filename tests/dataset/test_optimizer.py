"""The annealing lowers the energy on a sphere for every hand and is deterministic per seed."""
import pytest
import torch

from dexgrasp_hands.hand_specs import HAND_NAMES

from dexgrasp_dataset.config import InitSettings, STRADDLE_MAX_INSIDE, SynthesisConfig
from dexgrasp_dataset.energy import GraspEnergy
from dexgrasp_dataset.initialization import draw_starts, approach_axis, initial_configs, \
    straddle_inside_fraction
from dexgrasp_dataset.optimizer import _energy_and_grad, compiled_energy_and_grad, cpp_compiler, \
    optimize_grasps
from dexgrasp_dataset.synthesis import cached_hand_model

SMALL = SynthesisConfig(batch_size=8, n_hand_points=256).with_steps(60)


@pytest.mark.parametrize('hand', HAND_NAMES)
def test_optimizer_lowers_the_energy_on_a_sphere(hand, sphere_field):
    model = cached_hand_model(hand, 1024)
    result = optimize_grasps(model, sphere_field, SMALL, seed=1)
    assert torch.isfinite(result.config).all()
    assert result.energy.total.mean() < 0.9 * result.initial_energy.mean()
    assert result.energy.distance.mean() < result.initial_energy.new_tensor(1.0)       # metres, 4 contacts


def test_initialization_faces_the_palm_to_the_object(sphere_field):
    model = cached_hand_model('allegro', 1024)
    config = initial_configs(model, sphere_field, 16, torch.Generator().manual_seed(0))
    rotation, translation, _ = model.pose_from_config(config)
    approach = torch.einsum('bij,j->bi', rotation, approach_axis(model))
    to_object = -translation / translation.norm(dim=-1, keepdim=True)
    assert (approach * to_object).sum(-1).mean() > 0.5


def test_same_seed_same_grasps_other_seed_other_grasps(sphere_field):
    model = cached_hand_model('ezgripper', 1024)
    config = SynthesisConfig(batch_size=4, n_hand_points=128).with_steps(10)
    first = optimize_grasps(model, sphere_field, config, seed=7)
    again = optimize_grasps(model, sphere_field, config, seed=7)
    other = optimize_grasps(model, sphere_field, config, seed=8)
    assert torch.equal(first.config, again.config)
    assert torch.equal(first.contact_index, again.contact_index)
    assert not torch.allclose(first.config, other.config)


def test_scissor_mode_pinches_a_small_sphere_between_fingers_b_and_c(small_sphere_field):
    model = cached_hand_model('robotiq_3finger', 1024)
    config = SynthesisConfig.for_mode('scissor', batch_size=8, n_hand_points=256).with_steps(200)
    start = initial_configs(model, small_sphere_field, 8, torch.Generator().manual_seed(0), config.init,
                            'scissor')
    knuckles = [model.joint_names.index(joint) for joint, _ in model.spec.scissor_joints]
    assert torch.equal(start[:, 6:][:, knuckles], model.upper[knuckles].expand(8, -1))   # fully open
    result = optimize_grasps(model, small_sphere_field, config, seed=1)
    assert result.energy.total.mean() < 0.9 * result.initial_energy.mean()
    pads = model.pad_index('scissor')[result.contact_index]
    assert set(model.surface_finger_labels[pads].unique().tolist()) <= {2, 3}       # fingers B and C


def test_straddle_filter_keeps_starts_whose_open_fingers_pass_either_side_of_a_box(box_field):
    model = cached_hand_model('ezgripper', 1024)
    drawn, push = draw_starts(model, box_field, 64, torch.Generator().manual_seed(0), InitSettings(),
                              'flexion')
    unfiltered = straddle_inside_fraction(model, box_field, drawn, push + 0.01)
    assert (unfiltered > STRADDLE_MAX_INSIDE).float().mean() > 0.5      # most starts face a too-wide side
    assert (unfiltered <= STRADDLE_MAX_INSIDE).sum() >= 8               # some straddle the 6 cm side
    kept = initial_configs(model, box_field, 8, torch.Generator().manual_seed(0), straddle_depth_m=0.01,
                           straddle_oversample=8)
    again = initial_configs(model, box_field, 8, torch.Generator().manual_seed(0), straddle_depth_m=0.01,
                            straddle_oversample=8)
    assert torch.equal(kept, again)
    # every kept start is one of the 64 drawn, and one that passes
    matches = (kept[:, None] == drawn[None]).all(-1)
    assert matches.any(1).all()
    assert (unfiltered[matches.float().argmax(1)] <= STRADDLE_MAX_INSIDE).all()


def test_straddle_depth_zero_gives_the_old_starts(sphere_field):
    model = cached_hand_model('allegro', 1024)
    old, _ = draw_starts(model, sphere_field, 8, torch.Generator().manual_seed(3), InitSettings(), 'flexion')
    assert torch.equal(initial_configs(model, sphere_field, 8, torch.Generator().manual_seed(3)), old)


def test_configs_written_before_the_straddle_filter_keep_their_tags():
    config = SynthesisConfig()
    assert 'init_straddle_depth_m' not in config.to_dict()
    assert 'init_straddle_oversample' not in config.to_dict()
    straddled = SynthesisConfig(init_straddle_depth_m=0.01)
    assert straddled.tag() != config.tag()
    assert SynthesisConfig.from_dict(straddled.to_dict()) == straddled
    with pytest.raises(ValueError, match='straddle depth -0.01 m'):
        SynthesisConfig(init_straddle_depth_m=-0.01)
    with pytest.raises(ValueError, match='straddle oversample 0'):
        SynthesisConfig(init_straddle_oversample=0)
    with pytest.raises(ValueError, match='straddle filter is for flexion starts'):
        SynthesisConfig.for_mode('scissor', init_straddle_depth_m=0.01)


def test_an_unknown_grasp_mode_is_refused():
    with pytest.raises(ValueError, match="unknown grasp mode 'fist'"):
        SynthesisConfig(grasp_mode='fist')


@pytest.mark.skipif(cpp_compiler() is None, reason='torch.compile (inductor) needs a C++ compiler')
def test_compiled_energy_matches_eager_and_stays_deterministic(sphere_field):
    model = cached_hand_model('ezgripper', 1024)                        # the smallest graph to compile
    energy = GraspEnergy(model, sphere_field, SMALL)
    generator = torch.Generator().manual_seed(0)
    state = initial_configs(model, sphere_field, SMALL.batch_size, generator)
    contact_index = torch.randint(0, energy.n_candidates, (SMALL.batch_size, SMALL.n_contacts),
                                  generator=generator)
    eager, eager_grad = _energy_and_grad(energy, state, contact_index)
    compiled, compiled_grad = compiled_energy_and_grad()(energy, state, contact_index)
    for name, value in eager.__dict__.items():
        torch.testing.assert_close(getattr(compiled, name), value, rtol=1e-5, atol=1e-6, msg=name)
    torch.testing.assert_close(compiled_grad, eager_grad, rtol=1e-4, atol=1e-4 * eager_grad.abs().max())
    first = optimize_grasps(model, sphere_field, SMALL, seed=1, compiled=True)
    again = optimize_grasps(model, sphere_field, SMALL, seed=1, compiled=True)
    assert torch.equal(first.config, again.config)
    assert first.energy.total.mean() < 0.9 * first.initial_energy.mean()
