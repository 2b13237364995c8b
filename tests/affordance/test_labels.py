"""Label embeddings and cosine scoring."""
import numpy as np
import torch

from dexgrasp_affordance.config import ModelConfig
from dexgrasp_affordance.labels import (SEEN_LABELS, UNSEEN_SYNONYMS, label_to_text, nearest_labels)
from dexgrasp_affordance.model import OpenAD


def test_label_sets_follow_openad():
    assert len(SEEN_LABELS) == 19 and SEEN_LABELS[-1] == 'none'
    assert len(UNSEEN_SYNONYMS) == len(SEEN_LABELS)
    assert label_to_text('wrap_grasp') == 'wrap grasp'


def test_embeddings_are_unit_norm_and_cached(encoder):
    vectors = encoder.encode(SEEN_LABELS)
    assert vectors.shape == (19, 384) and vectors.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(vectors, axis=1), 1.0, atol=1e-5)
    model = encoder._model
    again = encoder.encode(['grasp', 'cut'])
    assert encoder._model is model  # served from the cache, no reload
    np.testing.assert_array_equal(again[0], vectors[0])


def test_synonyms_land_on_their_labels(encoder):
    label_vectors = encoder.encode(SEEN_LABELS)
    pairs = (('pour', 'pourable'), ('slice', 'cut'), ('hear', 'listen'), ('take a seat', 'sittable'))
    for text, label in pairs:
        match = nearest_labels(encoder.encode([text])[0], label_vectors, SEEN_LABELS, text=text)
        assert match.best_label == label, (text, match)
        assert match.similarities == sorted(match.similarities, reverse=True)


def test_logits_are_cosine_over_temperature():
    torch.manual_seed(0)
    config = ModelConfig(num_points=128, sa1_centers=32, sa2_centers=8, neighbours=8, width=8)
    model = OpenAD(config).eval()
    xyz = torch.rand(2, 128, 3) - 0.5
    labels = torch.randn(5, 384)
    with torch.no_grad():
        features = model.point_features(xyz)
        expected = features @ torch.nn.functional.normalize(labels, dim=-1).T
        logits = model(xyz, labels)
    np.testing.assert_allclose(features.norm(dim=-1).numpy(), 1.0, atol=1e-5)
    np.testing.assert_allclose(logits.numpy(), (expected / config.initial_temperature).numpy(),
                               rtol=1e-4, atol=1e-4)
    # Scaling an embedding changes nothing: only its direction counts.
    with torch.no_grad():
        np.testing.assert_allclose(model(xyz, 3.0 * labels).numpy(), logits.numpy(), rtol=1e-4, atol=1e-4)
