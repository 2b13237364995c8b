"""Shared fixtures of the affordance tests: import paths, the text encoder, a tiny checkpoint."""
import sys
from pathlib import Path

import numpy as np
import pytest

_SRC = Path(__file__).resolve().parents[2] / 'src'
# Prefer the built workspace (install/ on PYTHONPATH); fall back to the source tree so the library
# tests also run before a colcon build.
for package in ('dexgrasp_affordance', 'dexgrasp_hands'):
    try:
        __import__(package)
    except ImportError:
        sys.path.insert(0, str(_SRC / package))


@pytest.fixture(scope='session')
def encoder():
    """Return one MiniLM encoder for the whole session (loading takes a few seconds)."""
    from dexgrasp_affordance.labels import TextEncoder
    return TextEncoder()


@pytest.fixture(scope='session')
def tiny_config():
    """Return a model config small enough to train in seconds on two CPU cores."""
    from dexgrasp_affordance.config import ModelConfig, TrainConfig
    config = TrainConfig(batch_size=4, iterations=60, learning_rate=5e-3)
    config.model = ModelConfig(num_points=256, sa1_centers=64, sa2_centers=16, neighbours=8, width=8)
    config.data.procedural_train = 4
    return config


@pytest.fixture(scope='session')
def tiny_checkpoint(tmp_path_factory, tiny_config, encoder):
    """Write an untrained tiny checkpoint with the embeddings the tests use."""
    import torch
    from dexgrasp_affordance.checkpoint import save_checkpoint
    from dexgrasp_affordance.model import OpenAD
    from dexgrasp_affordance.train import text_cache_for_checkpoint
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp('checkpoint') / 'tiny.pt'
    save_checkpoint(path, OpenAD(tiny_config.model), tiny_config, text_cache_for_checkpoint(encoder))
    return path


@pytest.fixture
def rng():
    """Return a fixed random generator."""
    return np.random.default_rng(0)


@pytest.fixture(scope='session')
def segmenter():
    """Return the shipped checkpoint with its encoder (what the node serves)."""
    from dexgrasp_affordance.segmenter import AffordanceSegmenter
    return AffordanceSegmenter()
