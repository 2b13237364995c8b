"""The rotation ensemble: fixed rotations, the bare network for one, the mean softmax (normals rotated)."""
import dataclasses

import numpy as np
import pytest
import torch

from dexgrasp_affordance.checkpoint import load_checkpoint
from dexgrasp_affordance.model import ensemble_rotations, OpenAD, RotationEnsemble
from dexgrasp_affordance.segmenter import AffordanceSegmenter


def test_ensemble_rotations_start_with_the_identity_and_are_proper_and_fixed():
    rotations = ensemble_rotations(5)
    assert rotations.shape == (5, 3, 3)
    np.testing.assert_array_equal(rotations[0], np.eye(3, dtype=np.float32))
    for rotation in rotations:
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-5)
        assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_array_equal(rotations, ensemble_rotations(5))
    with pytest.raises(ValueError, match='at least 1'):
        ensemble_rotations(0)


@pytest.mark.parametrize('normals', [False, True])
def test_the_ensemble_is_the_mean_softmax_over_rotated_inputs(tiny_config, encoder, normals):
    torch.manual_seed(0)
    model = OpenAD(dataclasses.replace(tiny_config.model, normals=normals)).eval()
    points = torch.randn(2, tiny_config.model.num_points, 3)
    if normals:
        points = torch.cat([points, torch.nn.functional.normalize(torch.randn_like(points), dim=-1)], dim=-1)
    embeddings = torch.as_tensor(encoder.encode(['grasp', 'pour', 'none']))
    ensemble = RotationEnsemble(model, 3).eval()
    expected = 0
    with torch.no_grad():
        for rotation in ensemble.rotations:
            rotated = points[..., :3] @ rotation.T
            if normals:
                rotated = torch.cat([rotated, points[..., 3:] @ rotation.T], dim=-1)
            expected = expected + torch.softmax(model(rotated, embeddings), dim=-1) / 3
        got = torch.softmax(ensemble(points, embeddings), dim=-1)
        bare = torch.softmax(RotationEnsemble(model, 1)(points, embeddings), dim=-1)
        alone = torch.softmax(model(points, embeddings), dim=-1)
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(bare, alone, atol=1e-5, rtol=1e-4)


def test_the_segmenter_loads_an_ensemble_and_scores_every_point(tiny_checkpoint, rng):
    model = load_checkpoint(tiny_checkpoint, rotations=4)[0]
    assert isinstance(model, RotationEnsemble) and len(model.rotations) == 4
    assert isinstance(load_checkpoint(tiny_checkpoint)[0], OpenAD)
    segmenter = AffordanceSegmenter(tiny_checkpoint, rotations=4)
    points = rng.normal(scale=0.05, size=(500, 3)).astype(np.float32)
    result = segmenter.segment(points, 'pour')
    assert result.scores.shape == (500,)
    assert np.isfinite(result.scores).all() and (0 <= result.scores).all() and (result.scores <= 1).all()
