"""MultiHandDiffuser library: masked loss, overfitting, determinism, limits, frames, training loop."""
import numpy as np
import pytest
import torch

from conftest import HANDS, tiny_config


def _batch(data, rows):
    return data.batch(np.asarray(rows))


def test_padded_joints_do_not_change_the_loss(trained, tiny_data):
    policy = trained['policy']
    batch = _batch(tiny_data, range(len(tiny_data)))
    base = policy.compute_loss(batch, torch.Generator().manual_seed(3))
    changed = dict(batch, h=batch['h'] + (1 - batch['mask']) * torch.randn(batch['h'].shape) * 5)
    assert (changed['h'] != batch['h']).any()
    again = policy.compute_loss(changed, torch.Generator().manual_seed(3))
    assert torch.equal(base, again)


def test_tiny_model_overfits_a_handful_of_grasps(trained, tiny_data):
    losses = np.asarray(trained['losses'])
    assert losses[-30:].mean() < 0.6 * losses[:30].mean(), (losses[:30].mean(), losses[-30:].mean())
    policy = trained['policy'].eval()
    normalizer = policy.normalizer
    for class_id, hand in enumerate(HANDS):
        rows = np.flatnonzero(tiny_data.hand_class == class_id)
        out = policy.predict({'object_points': tiny_data.object_clouds[0], 'hand': hand, 'num_grasps': 16,
                              'rotation': torch.eye(3).expand(16, 3, 3), 'sampler': 'ddim', 'steps': 20,
                              'generator': torch.Generator().manual_seed(class_id)})
        cls = torch.full((16,), class_id)
        mask = normalizer.joint_mask[cls][:1]
        targets = normalizer.normalize(torch.as_tensor(tiny_data.h[rows]), cls[:len(rows)])
        uniform = (torch.rand(16, 27, generator=torch.Generator().manual_seed(99)) * 2 - 1) * mask

        def nearest(x):
            return ((x.unsqueeze(1) - targets.unsqueeze(0)).abs() * mask).sum(-1).amin(1) / mask.sum()
        error = nearest(normalizer.normalize(out['h_canonical'], cls)).median().item()
        chance = nearest(uniform).median().item()
        assert error < 0.75 * chance, (hand, error, chance)


def test_seeded_sampling_is_deterministic(tiny_sampler, tiny_data):
    points = tiny_data.object_clouds[0]
    a = tiny_sampler.sample(points, 'barrett', 6, 'ddim', 5, seed=7).grasps
    b = tiny_sampler.sample(points, 'barrett', 6, 'ddim', 5, seed=7).grasps
    c = tiny_sampler.sample(points, 'barrett', 6, 'ddim', 5, seed=8).grasps
    assert np.array_equal(a.theta, b.theta) and np.array_equal(a.translation, b.translation)
    assert np.array_equal(a.rotation, b.rotation)
    assert not np.allclose(a.theta, c.theta)
    d = tiny_sampler.sample(points, 'ezgripper', 3, 'ddpm', seed=1).grasps
    e = tiny_sampler.sample(points, 'ezgripper', 3, 'ddpm', seed=1).grasps
    assert np.array_equal(d.theta, e.theta)


def test_samples_respect_joint_limits(tiny_sampler, tiny_data):
    from dexgrasp_sampler.hand_cloud import hand_model
    for hand in HANDS:
        model = hand_model(hand)
        grasps = tiny_sampler.sample(tiny_data.object_clouds[0] * 3.0, hand, 32, 'ddim', 2, seed=0).grasps
        assert grasps.theta.shape == (32, model.dof)
        assert (grasps.theta >= model.lower.numpy() - 1e-6).all()
        assert (grasps.theta <= model.upper.numpy() + 1e-6).all()


def test_rotation_round_trip_is_exact():
    from dexgrasp_sampler.hand_cloud import hand_model
    from dexgrasp_sampler.policy import random_rotations, rotate_into_grasp_frame
    model = hand_model('barrett')
    generator = torch.Generator().manual_seed(0)
    rotation = random_rotations(16, generator, torch.float64)
    identity = torch.eye(3, dtype=torch.float64).expand(16, 3, 3)
    assert torch.allclose(rotation @ rotation.transpose(1, 2), identity, atol=1e-12)
    translation = torch.randn(16, 3, generator=generator, dtype=torch.float64) * 0.1
    theta = model.random_theta(16, generator).double()
    h = model.canonical_h(rotation, translation, theta)
    back_rotation, back_translation, back_theta = model.pose_from_canonical_h(h, rotation)
    assert torch.allclose(back_translation, translation, atol=1e-12, rtol=0)
    assert torch.equal(back_theta, theta) and torch.equal(back_rotation, rotation)
    # the object cloud the network sees is the object in the grasp's rotated frame: rotating it back is exact
    points = torch.randn(50, 3, generator=generator, dtype=torch.float64)
    seen = rotate_into_grasp_frame(points, rotation)
    assert torch.allclose(torch.einsum('bij,bnj->bni', rotation, seen), points.expand(16, -1, -1), atol=1e-12)


def test_grasps_come_back_in_the_input_frame(tiny_sampler, tiny_data):
    points = tiny_data.object_clouds[0].astype(np.float64)
    offset = np.array([0.7, -1.2, 0.35])
    here = tiny_sampler.sample(points, 'ezgripper', 5, 'ddim', 4, seed=3).grasps
    moved = tiny_sampler.sample(points + offset, 'ezgripper', 5, 'ddim', 4, seed=3).grasps
    np.testing.assert_allclose(moved.translation - offset, here.translation, atol=1e-5)
    np.testing.assert_allclose(moved.theta, here.theta, atol=1e-5)


def test_checkpoint_has_config_data_and_normalizer(trained):
    from dexgrasp_sampler.config import SamplerConfig
    state = torch.load(trained['final'], weights_only=False)
    config = SamplerConfig.from_dict(state['config'])
    assert config.ablation == 'fullset' and config.model.width == 64
    assert state['data']['source'] == 'synthetic test grasps'
    assert 'normalizer.joint_lower' in state['model']


def test_every_ablation_is_a_config_of_the_same_code(tiny_data):
    from dataclasses import replace
    from dexgrasp_sampler.config import ABLATIONS, ablation_config, TrainConfig
    from dexgrasp_sampler.policy import MultiHandDiffuser
    from dexgrasp_sampler.workspace import fitted_normalizer
    base = tiny_config()
    batch = tiny_data.batch(np.arange(4))
    for name in ABLATIONS:
        train = TrainConfig(hands=('ezgripper',)) if name == 'baseline' else TrainConfig()
        config = ablation_config(name, base.model, base.diffusion, train)
        policy = MultiHandDiffuser(config, fitted_normalizer(tiny_data))
        assert torch.isfinite(policy.compute_loss(batch))
    with pytest.raises(ValueError, match='one model per hand'):
        ablation_config('baseline')
    assert replace(base, ablation='pc').ablation == 'pc'


def test_resume_continues_where_it_stopped(tiny_data, tmp_path):
    from dexgrasp_sampler.workspace import train
    first = train(tiny_config(6, checkpoint_every=3, log_every=3), tmp_path, data=tiny_data, progress=False)
    assert len(first['losses']) == 6 and (tmp_path / 'ckpt_000003.pt').exists()
    second = train(tiny_config(9, checkpoint_every=3, log_every=3), tmp_path, resume=True, data=tiny_data,
                   progress=False)
    assert len(second['losses']) == 3
    rows = (tmp_path / 'train_log.csv').read_text().strip().splitlines()
    assert [r.split(',')[0] for r in rows[1:]] == ['3', '6', '9']
    assert (tmp_path / 'loss_curve.png').stat().st_size > 1000


def _warm_config(n_iterations, init_from, **model):
    from dataclasses import replace
    config = tiny_config(n_iterations, lr=0.0)    # lr 0: the weights can only come from the checkpoint
    return replace(config, model=replace(config.model, **model),
                   train=replace(config.train, init_from=str(init_from)))


def test_warm_start_begins_at_the_checkpoint(trained, tiny_data, tmp_path):
    from dexgrasp_sampler.workspace import train
    result = train(_warm_config(2, trained['final']), tmp_path, data=tiny_data, progress=False)
    start = torch.load(trained['final'], weights_only=False)
    warm = torch.load(result['final'], weights_only=False)
    assert warm['init_from']['path'] == str(trained['final']) and warm['init_from']['iteration'] == 700
    for name, value in start['model'].items():
        assert torch.allclose(warm['model'][name], value, rtol=0, atol=1e-6), name   # normalizer too
    assert np.mean(result['losses']) < 2 * np.mean(trained['losses'][-25:])


def test_warm_start_refuses_another_network_or_a_missing_file(trained, tmp_path):
    from dexgrasp_sampler.workspace import main, read_warm_start
    with pytest.raises(ValueError, match='model config differs'):
        read_warm_start(_warm_config(2, trained['final'], width=32))
    with pytest.raises(ValueError, match='no such checkpoint'):
        read_warm_start(_warm_config(2, tmp_path / 'missing.pt'))
    torch.save({'format': 'something else'}, tmp_path / 'other.pt')
    with pytest.raises(ValueError, match='not a dexgrasp_sampler_checkpoint'):
        read_warm_start(_warm_config(2, tmp_path / 'other.pt'))
    assert main(['--init-from', str(tmp_path / 'missing.pt'), '--out', str(tmp_path / 'out')]) == 2
    assert not (tmp_path / 'out').exists()


def test_weight_average_forgets_the_first_weights():
    from dexgrasp_sampler.workspace import ema_decay
    assert ema_decay(1, 0.999) < 0.2 and ema_decay(10 ** 6, 0.999) == 0.999
    kept = np.prod([ema_decay(i, 0.999) for i in range(1, 1001)])   # share of the first weights at 1000
    assert kept < 0.01


def test_training_refuses_objects_kept_for_evaluation(tmp_path):
    """The test split and the wide held-out set (issue 30) keep their meaning only if no model saw them."""
    from dexgrasp_sampler.config import TrainConfig
    from dexgrasp_sampler.dataset import load_training_data
    from dexgrasp_hands.objects import multidex_split
    trained_on = multidex_split()['train'][0]
    for objects in (('ycb+mug',), (trained_on, 'test'), ('wide-holdout',), ('contactdb+apple',)):
        with pytest.raises(ValueError, match='kept for evaluation'):
            load_training_data(TrainConfig(data_root=str(tmp_path), objects=objects), 256)
    with pytest.raises(FileNotFoundError):      # a training object passes the check; there is no data here
        load_training_data(TrainConfig(data_root=str(tmp_path), objects=(trained_on, 'wide-train')), 256)


def test_single_view_copies_show_each_grasp_through_camera_views_centred_as_the_sampler_centres():
    """Issue 26: --single-view-copies trains on what one depth camera sees, the grasp kept on the object."""
    from dexgrasp_hands.objects import load_object
    from dexgrasp_sampler.config import TrainConfig
    from dexgrasp_sampler.dataset import load_training_data, single_view_points, training_view
    from dexgrasp_sampler.sampler import prepare_cloud
    name = 'contactdb+cube_medium'
    full = load_training_data(TrainConfig(objects=(name,), hands=('allegro',)), 256)
    views = load_training_data(TrainConfig(objects=(name,), hands=('allegro',), single_view_copies=2), 256)
    n = len(full)
    assert len(views) == 3 * n and views.object_names == [name, f'{name}#view0', f'{name}#view1']
    assert views.info['single_view_copies'] == 2 and views.info['n_grasps'] == n
    np.testing.assert_array_equal(views.h[:n], full.h)
    for k in (1, 2):
        rows = slice(k * n, (k + 1) * n)
        assert np.all(views.object_index[rows] == k)
        points = single_view_points(load_object(name).mesh, *training_view(name, k - 1, 2), seed=k - 1)
        cloud, centre = prepare_cloud(points, 256)
        np.testing.assert_allclose(views.object_clouds[k], cloud, atol=1e-6)
        # the same grasp on the object: the view's frame is the object's moved by the view's centre
        on_object = np.einsum('nij,nj->ni', views.rotation[rows], views.h[rows, :3]) + centre
        in_full = np.einsum('nij,nj->ni', full.rotation, full.h[:, :3])
        np.testing.assert_allclose(on_object, in_full, atol=1e-5)
        assert np.linalg.norm(centre) > 0.005          # a view's box is not the object's
