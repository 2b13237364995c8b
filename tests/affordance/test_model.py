"""A tiny model learns, checkpoints round-trip, the segmenter scores and refuses input."""
import copy

import numpy as np
import pytest
import torch

from dexgrasp_affordance.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from dexgrasp_affordance.data.dataset import procedural_set
from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_affordance.model import OpenAD, affordance_loss, class_weights
from dexgrasp_affordance.segmenter import AffordanceSegmenter, SegmentationError
from dexgrasp_affordance.train import train


def test_tiny_model_overfits_a_few_objects(tiny_config, encoder):
    torch.manual_seed(0)
    clouds = procedural_set(tiny_config.data, 'train', 4, tiny_config.model.num_points)
    model = OpenAD(tiny_config.model)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    embeddings = torch.as_tensor(encoder.encode(SEEN_LABELS))
    weights = class_weights(clouds.label_counts())
    points, labels = torch.as_tensor(clouds.points), torch.as_tensor(clouds.labels)
    losses = []
    for _ in range(40):
        loss = affordance_loss(model(points, embeddings), labels, weights)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5]), losses[::10]


def test_class_weights_favour_rare_labels():
    weights = class_weights(np.array([100, 10, 0, 1]))
    assert weights[0] == pytest.approx(1.0)
    assert weights[3] > weights[1] > weights[0]
    assert torch.isfinite(weights).all()


def test_training_command_checkpoints_and_resumes(tmp_path, tiny_config, encoder):
    tiny_config = copy.deepcopy(tiny_config)  # the fixture is shared with the other tests
    tiny_config.iterations, tiny_config.checkpoint_every, tiny_config.eval_every = 4, 2, 4
    tiny_config.data.real_variants = 1
    tiny_config.data.real_train, tiny_config.data.ycb_train = ('cup',), ('ycb+032_knife',)
    tiny_config.data.procedural_eval = 4
    train(tiny_config, tmp_path, log_every=2, encoder=encoder)
    assert (tmp_path / 'last.pt').is_file() and (tmp_path / 'curves.png').is_file()
    first = torch.load(tmp_path / 'last.pt', weights_only=False)
    assert first['step'] == 4
    tiny_config.iterations = 6
    train(tiny_config, tmp_path, resume=True, log_every=2, encoder=encoder)
    assert torch.load(tmp_path / 'last.pt', weights_only=False)['step'] == 6


def test_checkpoint_round_trip(tmp_path, tiny_config, tiny_checkpoint):
    model, config, labels, cache, payload = load_checkpoint(tiny_checkpoint)
    assert labels == list(SEEN_LABELS) and config == tiny_config
    assert payload['normalization'] == 'centroid_unit_sphere'
    assert {'grasp', 'slice', 'hold it by the handle'} <= set(cache)
    copy_path = tmp_path / 'copy.pt'
    save_checkpoint(copy_path, model, config, cache)
    again, *_ = load_checkpoint(copy_path)
    xyz = torch.rand(1, config.model.num_points, 3) - 0.5
    embeddings = torch.as_tensor(np.stack([cache['grasp'], cache['none']]))
    with torch.no_grad():
        np.testing.assert_array_equal(model(xyz, embeddings).numpy(), again(xyz, embeddings).numpy())
    (tmp_path / 'broken.pt').write_bytes(b'not a checkpoint')
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path / 'broken.pt')


def test_segmenter_scores_every_point_and_refuses_bad_input(tiny_checkpoint, rng):
    segmenter = AffordanceSegmenter(tiny_checkpoint)
    points = rng.normal(size=(700, 3)).astype(np.float32) * 0.05
    result = segmenter.segment(points, 'pour')
    assert result.scores.shape == (700,) and ((result.scores >= 0) & (result.scores <= 1)).all()
    assert result.match.best_label == 'pourable'
    np.testing.assert_array_equal(segmenter.segment(points, 'pour').scores, result.scores)  # deterministic
    with pytest.raises(SegmentationError, match='empty'):
        segmenter.segment(points, '  ')
    with pytest.raises(SegmentationError, match='NaN'):
        segmenter.segment(np.full((100, 3), np.nan, np.float32), 'grasp')
    with pytest.raises(SegmentationError, match='need at least'):
        segmenter.segment(points[:3], 'grasp')


def test_normals_start_at_zero_so_a_widened_network_computes_what_the_xyz_one_did(tiny_config, encoder):
    from dataclasses import replace
    from dexgrasp_affordance.train import widened_state
    torch.manual_seed(0)
    xyz_model = OpenAD(tiny_config.model).eval()
    normals_model = OpenAD(replace(tiny_config.model, normals=True))
    normals_model.load_state_dict(widened_state(xyz_model.state_dict(), normals_model.state_dict()))
    normals_model.eval()
    points = torch.rand(2, tiny_config.model.num_points, 3) - 0.5
    normals = torch.nn.functional.normalize(torch.randn_like(points), dim=-1)
    embeddings = torch.as_tensor(encoder.encode(['grasp', 'pourable', 'none']))
    with torch.no_grad():
        np.testing.assert_allclose(normals_model(torch.cat([points, normals], -1), embeddings).numpy(),
                                   xyz_model(points, embeddings).numpy(), rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match='reads 6 channels'):
        normals_model(points, embeddings)


def test_a_normals_network_trains_on_estimated_normals_and_segments(tmp_path, tiny_config, encoder, rng):
    from dataclasses import replace
    from dexgrasp_affordance.data.dataset import AugmentedLoader
    from dexgrasp_affordance.train import text_cache_for_checkpoint
    config = copy.deepcopy(tiny_config)
    config.model = replace(config.model, normals=True)
    clouds = procedural_set(config.data, 'train', 4, config.model.num_points, normals=True)
    assert clouds.normals.shape == clouds.points.shape
    np.testing.assert_allclose(np.linalg.norm(clouds.normals, axis=-1), 1.0, atol=1e-4)
    inputs, _ = next(iter(AugmentedLoader(clouds, 2, seed=0)))
    assert inputs.shape == (2, config.model.num_points, 6)
    np.testing.assert_allclose(inputs[..., 3:].norm(dim=-1).numpy(), 1.0, atol=1e-4)   # rotated, stretched
    path = tmp_path / 'normals.pt'
    torch.manual_seed(0)
    save_checkpoint(path, OpenAD(config.model), config, text_cache_for_checkpoint(encoder))
    segmenter = AffordanceSegmenter(path)
    points = rng.normal(size=(700, 3)).astype(np.float32) * 0.05
    full = segmenter.segment(points, 'pour')
    seen = segmenter.segment(points, 'pour', viewpoint=(0.0, 0.0, 1.0))
    assert full.scores.shape == seen.scores.shape == (700,)
    assert not np.array_equal(full.scores, seen.scores)    # the normals, and so the scores, follow the camera
