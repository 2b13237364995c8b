"""Hold-mask sampling (issue 25): training regions, the warm start, the sampler's regions."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from dexgrasp_sampler.config import ANY, HOLD, KEEP_AWAY
from dexgrasp_sampler.sampler import SampleRequestError

from conftest import OBJECT, synthetic_grasp_sets, tiny_config


@pytest.fixture(scope='module')
def data():
    """Synthetic grasps (random base rotations) with every cloud point's distance to the posed hand."""
    from dexgrasp_sampler.dataset import build_training_data
    grasps = synthetic_grasp_sets(seed=3, random_rotation=True)
    return build_training_data(grasps, 256, 0, {}).with_hand_distances(n_hand_points=512), grasps


def test_hand_distances_are_taken_in_the_object_frame(data):
    """The canonical frame's distances equal those of the grasp posed in the object frame (R, t)."""
    from dexgrasp_hands.hand_model import HandModel
    from dexgrasp_sampler.dataset import object_cloud
    training, grasp_sets = data
    cloud = torch.as_tensor(object_cloud(OBJECT, 256, 0))
    row = 0
    for grasps in grasp_sets:
        model = HandModel(grasps.hand, n_surface_points=512, seed=0)
        with torch.no_grad():
            hands = model.surface_cloud(model.config_from_grasp_set(grasps).float()).points
        for hand in hands:
            expected = torch.cdist(cloud, hand).amin(dim=1).numpy()
            np.testing.assert_allclose(training.hand_distance[row].astype(np.float32), expected, atol=2e-3)
            row += 1


def test_hold_masks_mark_the_points_near_the_hand(data):
    """Share 1: HOLD within the radius, KEEP_AWAY beyond it; share 0: ANY everywhere."""
    training, _ = data
    index = np.arange(len(training))
    rng = np.random.default_rng(0)
    masks = training.hold_masks(index, rng, 1.0, (0.03, 0.03))
    near = training.hand_distance[index].astype(np.float32) < 0.03
    np.testing.assert_array_equal(masks, np.where(near, HOLD, KEEP_AWAY))
    assert (training.hold_masks(index, rng, 0.0, (0.03, 0.03)) == ANY).all()


def test_a_widened_model_without_a_region_is_the_model_it_started_from():
    """The warm start keeps the old columns; with no region (ANY) the noise prediction is unchanged."""
    from dexgrasp_sampler.policy import MultiHandDiffuser
    from dexgrasp_sampler.workspace import widened_weights
    plain_config = tiny_config()
    torch.manual_seed(0)
    plain = MultiHandDiffuser(plain_config)
    held = MultiHandDiffuser(replace(plain_config, model=replace(plain_config.model, use_hold_mask=True)))
    held.load_state_dict(widened_weights(plain.state_dict(), held))
    points = torch.randn(2, 256, 3) * 0.05
    hand_points = torch.randn(2, plain_config.model.hand_points, 4) * 0.05
    x_t, mask = torch.randn(2, 27), torch.ones(2, 27)
    steps, hand_class = torch.tensor([3, 50]), torch.tensor([0, 1])
    with torch.no_grad():
        expected = plain.network(x_t, steps, mask, hand_class, plain.network.object_condition(points),
                                 hand_points)
        unchanged = held.network(x_t, steps, mask, hand_class, held.network.object_condition(points),
                                 hand_points)
        region = torch.where(points[..., 0] > 0, HOLD, KEEP_AWAY)
        with_region = held.network.object_condition(points, None, region)
        moved = held.network(x_t, steps, mask, hand_class, with_region, hand_points)
    torch.testing.assert_close(unchanged, expected)
    assert not torch.allclose(moved, expected), 'a region must reach the network'


def test_the_plain_checkpoint_refuses_a_hold_region():
    """A hold region needs a hold-mask checkpoint; the shipped whole-object one says so."""
    from dexgrasp_sampler.sampler import GraspSampler
    sampler = GraspSampler()
    cloud = np.random.default_rng(0).normal(size=(300, 3)) * 0.04
    with pytest.raises(SampleRequestError, match='hold-mask checkpoint'):
        sampler.sample(cloud, 'allegro', 4, seed=0, hold=cloud[:, 0] > 0)


def test_region_guidance_weights_between_no_region_and_the_region():
    """Weight 0 samples as without a region, weight 1 as the region alone (same seed, same rotations)."""
    from dexgrasp_sampler.policy import MultiHandDiffuser, random_rotations
    from dexgrasp_sampler.workspace import fitted_normalizer
    from dexgrasp_sampler.dataset import build_training_data
    config = tiny_config()
    config = replace(config, model=replace(config.model, use_hold_mask=True))
    torch.manual_seed(0)
    policy = MultiHandDiffuser(config, fitted_normalizer(
        build_training_data(synthetic_grasp_sets(), 256, 0, {}))).eval()
    torch.nn.init.normal_(policy.network.region_mlp[-1].weight, std=0.5)     # a region that matters
    points = np.random.default_rng(0).normal(size=(256, 3)).astype(np.float32) * 0.04
    region = np.where(points[:, 0] > 0, HOLD, KEEP_AWAY)
    rotation = random_rotations(4, torch.Generator().manual_seed(1))

    def sample(**extra):
        obs = dict(object_points=points, hand='barrett', num_grasps=4, steps=4, rotation=rotation,
                   generator=torch.Generator().manual_seed(2), **extra)
        return policy.predict(obs)['h_canonical']

    plain, held = sample(), sample(object_hold=region)
    torch.testing.assert_close(sample(object_hold=region, hold_weight=0.0), plain)
    torch.testing.assert_close(sample(object_hold=region, hold_weight=1.0), held)
    assert not torch.allclose(held, plain)
