"""The sampler library in any frame and with any 64-bit seed."""
import numpy as np
import pytest

from dexgrasp_sampler.sampler import torch_seed


@pytest.mark.parametrize('offset', [[2.0, 0.0, 0.0], [0.0, 5.0, -1.0], [100.0, 0.0, 0.0], [-37.3, 61.2, 4.4]])
def test_the_same_object_anywhere_in_the_frame_gets_the_same_grasps(tiny_sampler, tiny_data, offset):
    points = tiny_data.object_clouds[0].astype(np.float32)
    near = tiny_sampler.sample(points, 'barrett', 6, 'ddim', 4, seed=3).grasps
    # The cloud travels as float32: 100 m away its coordinates are quantized to 8 um.
    far = tiny_sampler.sample((points + np.float32(offset)).astype(np.float32), 'barrett', 6, 'ddim', 4,
                              seed=3).grasps
    np.testing.assert_allclose(far.translation - offset, near.translation, atol=1e-4)
    np.testing.assert_allclose(far.rotation, near.rotation, atol=1e-3)
    np.testing.assert_allclose(far.theta, near.theta, atol=1e-3)


def test_seeds_that_differ_only_above_bit_32_give_different_grasps(tiny_sampler, tiny_data):
    points = tiny_data.object_clouds[0]
    low = tiny_sampler.sample(points, 'barrett', 4, 'ddim', 4, seed=5).grasps
    high = tiny_sampler.sample(points, 'barrett', 4, 'ddim', 4, seed=5 + 2 ** 32).grasps
    again = tiny_sampler.sample(points, 'barrett', 4, 'ddim', 4, seed=5 + 2 ** 32).grasps
    assert not np.allclose(low.theta, high.theta)
    np.testing.assert_array_equal(high.theta, again.theta)
    assert torch_seed(5) == 5 and torch_seed(2 ** 32 - 1) == 2 ** 32 - 1     # seeds below 2^32 unchanged
    assert torch_seed(2 ** 63 - 1) != torch_seed(2 ** 63 - 2)


def test_a_large_request_denoised_in_parts_gets_the_grasps_of_one_batch(tiny_sampler, tiny_data, monkeypatch):
    from dexgrasp_sampler import policy
    points = tiny_data.object_clouds[0]
    monkeypatch.setattr(policy, 'MAX_BATCH', 4)
    parts = tiny_sampler.sample(points, 'barrett', 10, 'ddim', 4, seed=7).grasps    # parts of 4, 4 and 2
    monkeypatch.setattr(policy, 'MAX_BATCH', 1024)
    whole = tiny_sampler.sample(points, 'barrett', 10, 'ddim', 4, seed=7).grasps
    np.testing.assert_array_equal(parts.rotation, whole.rotation)
    np.testing.assert_allclose(parts.translation, whole.translation, atol=1e-5)
    np.testing.assert_allclose(parts.theta, whole.theta, atol=1e-4)
