"""Shared fixtures: a handful of synthetic grasps and a tiny MultiHandDiffuser overfitted on them."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from dexgrasp_hands.grasp_set import GraspSet

HANDS = ('ezgripper', 'barrett')
OBJECT = 'contactdb+cube_medium'
N_PER_HAND = 4


@pytest.fixture(scope='session', autouse=True)
def one_thread():
    """Share the CPU politely."""
    torch.set_num_threads(1)


def synthetic_grasp_sets(seed: int = 0, random_rotation: bool = False) -> list:
    """Return N_PER_HAND random grasps per hand: canonical translation in a box, joints in limits."""
    from dexgrasp_sampler.hand_cloud import hand_model
    from dexgrasp_sampler.policy import random_rotations
    generator = torch.Generator().manual_seed(seed)
    sets = []
    for hand in HANDS:
        model = hand_model(hand)
        rotation = random_rotations(N_PER_HAND, generator, torch.float64) if random_rotation else \
            torch.eye(3, dtype=torch.float64).expand(N_PER_HAND, 3, 3).clone()
        local = (torch.rand(N_PER_HAND, 3, generator=generator, dtype=torch.float64) - 0.5) * 0.2
        translation = torch.einsum('bij,bj->bi', rotation, local)
        theta = model.random_theta(N_PER_HAND, generator).double()
        sets.append(GraspSet(hand, rotation.numpy(), translation.numpy(), theta.numpy(), object_name=OBJECT))
    return sets


def tiny_config(n_iterations: int = 700, **train):
    """Return a small fullset config that trains in seconds on one CPU thread.

    700 iterations: at 400 the overfit test (limit 0.75) was marginal, barrett error/chance 0.69, 0.90,
    0.73 for training seeds 0, 1, 2 before the issue-5 changes and 0.92, 0.83, 0.86 after; at 700 it is
    0.61, 0.66, 0.61.
    """
    from dexgrasp_sampler.config import ablation_config, DiffusionConfig, ModelConfig, TrainConfig
    model = replace(ModelConfig(), width=64, n_layers=2, object_points=256, object_centroids=16)
    train_config = TrainConfig(**dict(dict(n_iterations=n_iterations, batch_size=16, lr=3e-3, ema_decay=0.9,
                                           checkpoint_every=10 ** 6, log_every=10), **train))
    return ablation_config('fullset', model, DiffusionConfig(n_steps=100), train_config)


@pytest.fixture(scope='session')
def tiny_data():
    """Return the TrainingData of the synthetic grasps."""
    from dexgrasp_sampler.dataset import build_training_data
    return build_training_data(synthetic_grasp_sets(), 256, 0, {'source': 'synthetic test grasps'})


@pytest.fixture(scope='session')
def trained(tiny_data, tmp_path_factory):
    """Train the tiny model once: returns the train() result (losses, final checkpoint path, policy)."""
    from dexgrasp_sampler.workspace import train
    out = tmp_path_factory.mktemp('tiny_train')
    return train(tiny_config(), out, data=tiny_data, progress=False)


@pytest.fixture(scope='session')
def tiny_sampler(trained):
    """Return a GraspSampler over the tiny model's shipped-form checkpoint."""
    from dexgrasp_sampler.sampler import GraspSampler
    return GraspSampler(trained['final'])


@pytest.fixture
def rng():
    """Return a seeded numpy generator."""
    return np.random.default_rng(0)
