"""Shards judged under other validator settings are found and re-judged in place; deep grasps are capped."""
import numpy as np

from dexgrasp_hands.grasp_set import GraspSet, read_metadata

from dexgrasp_dataset.dataset import load_dataset, MAX_TRAINING_PENETRATION_M, read_index, rebuild_index, \
    write_shard
from dexgrasp_dataset.revalidate import revalidate_shard, stale_shards
from dexgrasp_dataset.validation import validate
from test_dataset_format import _metadata, _random_grasps

OLD = {'protocol': 'paper:old', 'settings_hash': 'aaaa'}
NEW = {'protocol': 'paper:new', 'settings_hash': 'bbbb'}


def _judge(valid, penetration_m):
    def validator(grasps, object_name):
        n = len(grasps)
        extras = dict(valid=np.asarray(valid, bool), displacement_m=np.zeros((n, 6)),
                      penetration_m=np.asarray(penetration_m, float))
        return GraspSet(grasps.hand, grasps.rotation, grasps.translation, grasps.theta, object_name, '',
                        extras)
    return validator


def _write(root, valid, penetration_m, settings):
    grasps = validate(_random_grasps(), 'contactdb+cube_small', validator=_judge(valid, penetration_m))
    write_shard(root, grasps, dict(_metadata(grasps, True), n_valid=int(np.sum(valid)), physics=settings))
    rebuild_index(root)
    return grasps


def test_stale_shards_are_rejudged_in_place(tmp_path):
    original = _write(tmp_path, [1, 1, 1, 0, 0], [0.0] * 5, OLD)
    assert len(stale_shards(tmp_path, OLD)) == 0
    (shard_path,) = stale_shards(tmp_path, NEW)
    # the shard stores its three valid grasps; the new settings keep two of them
    metadata = revalidate_shard(tmp_path, shard_path, NEW, validator=_judge([0, 1, 1], [0.0] * 3))
    assert metadata['n_valid_before'] == 3 and metadata['n_valid'] == 2 and metadata['physics'] == NEW
    assert read_metadata(shard_path)['physics'] == NEW
    assert len(stale_shards(tmp_path, NEW)) == 0
    rebuild_index(tmp_path)
    assert read_index(tmp_path)['shards'][0]['n_valid'] == 2
    dataset = load_dataset(tmp_path)
    np.testing.assert_allclose(dataset.rotation, original.rotation[[1, 2]], atol=1e-6)   # poses kept


def test_training_leaves_out_deep_grasps(tmp_path):
    deep = MAX_TRAINING_PENETRATION_M * 2
    _write(tmp_path, [1, 1, 1, 1, 0], [0.001, deep, 0.002, deep, 0.0], OLD)
    assert len(load_dataset(tmp_path)) == 2
    assert len(load_dataset(tmp_path, max_penetration_m=None)) == 4
