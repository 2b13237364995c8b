"""harvest_grasps (issue 30): the sampler's own valid grasps as validated shards that training reads."""
import json

import numpy as np
import pytest

from dexgrasp_sampler.evaluation import SamplerSetup

pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')

OBJECT = 'ycb+fork'       # a wide-train object outside the MultiDex split: thin, quick to judge
SETUP = SamplerSetup(None, 'ddim', 4, 512)


def _config(n=8, depth=None):
    from dexgrasp_sampler.harvest import HarvestConfig
    return HarvestConfig.of(SETUP, n, depth)


def test_harvest_writes_the_valid_grasps_as_validated_shards_and_resumes(tmp_path):
    from dexgrasp_dataset.dataset import read_index
    from dexgrasp_hands.grasp_set import GraspSet
    from dexgrasp_sampler.harvest import harvest, summary
    written = harvest(tmp_path, SETUP, _config(), ['allegro'], [OBJECT], rounds=2)
    assert [(m['hand'], m['object'], m['seed']) for m in written] == [('allegro', OBJECT, r) for r in (0, 1)]
    shards = read_index(tmp_path)['shards']
    assert len(shards) == 2 and all(s['validated'] and s['n_tried'] == 8 for s in shards)
    for shard in shards:
        grasps = GraspSet.load(tmp_path / shard['file'])
        assert len(grasps) == shard['n_valid'] and np.all(grasps.extras['valid'])
        assert np.all(np.isfinite(grasps.extras['physics_penetration_m']))
    assert json.loads((tmp_path / 'configs' / f"{shards[0]['config_tag']}.json").read_text())['source'] \
        == 'harvest_grasps'
    assert '| allegro | 1 | 16 |' in summary(tmp_path)
    # a rerun finds every shard on disk and writes nothing; one more round writes only that round
    assert harvest(tmp_path, SETUP, _config(), ['allegro'], [OBJECT], rounds=2) == []
    assert [m['seed'] for m in harvest(tmp_path, SETUP, _config(), ['allegro'], [OBJECT], rounds=3)] == [2]
    later = harvest(tmp_path / 'later', SETUP, _config(), ['allegro'], [OBJECT], rounds=1, first_round=3)
    assert [m['seed'] for m in later] == [3]


def test_the_same_shard_comes_out_the_same_and_a_depth_cap_narrows_it(tmp_path):
    from dexgrasp_sampler.harvest import harvest_shard
    _, first, _ = harvest_shard(SETUP, _config(), ('barrett', OBJECT, 0))
    _, again, _ = harvest_shard(SETUP, _config(), ('barrett', OBJECT, 0))
    np.testing.assert_allclose(first.theta, again.theta, atol=1e-5)
    assert np.array_equal(first.extras['valid'], again.extras['valid'])
    _, capped, _ = harvest_shard(SETUP, _config(depth=0.0), ('barrett', OBJECT, 0))
    assert not capped.extras['valid'].any()      # nothing holds without touching the object


def test_harvest_refuses_evaluation_objects(tmp_path):
    from dexgrasp_sampler.harvest import harvest, main
    with pytest.raises(ValueError, match='kept for evaluation'):
        harvest(tmp_path, SETUP, _config(), ['allegro'], ['ycb+mug'], rounds=1)
    assert main(['--root', str(tmp_path / 'h'), '--objects', 'wide-holdout', '--n', '2']) == 2
    assert not (tmp_path / 'h').exists()


def test_training_reads_the_extra_roots_with_the_main_one(tmp_path):
    from dexgrasp_sampler.config import TrainConfig
    from dexgrasp_sampler.dataset import load_training_data
    from dexgrasp_sampler.harvest import harvest
    from dexgrasp_hands.objects import multidex_split
    harvest(tmp_path, SETUP, _config(n=16), ['allegro'], [OBJECT], rounds=1)
    trained_on = multidex_split()['train'][0]
    alone = load_training_data(TrainConfig(objects=(trained_on,), hands=('allegro',)), 128)
    both = load_training_data(TrainConfig(objects=(trained_on, OBJECT), hands=('allegro',),
                                          extra_data_roots=(str(tmp_path),)), 128)
    harvested = len(both) - len(alone)
    assert harvested > 0 and both.object_names == sorted([trained_on, OBJECT])
    assert both.info['extra_data_roots'][0]['data_root'] == str(tmp_path.resolve())
    assert 'extra_data_roots' not in alone.info


def test_two_dask_workers_harvest_the_shards_one_process_harvests(tmp_path):
    """--scheduler dask: the same shard files as a serial run, but for the timings (issue 30)."""
    from dexgrasp_hands.grasp_set import GraspSet, read_metadata
    from dexgrasp_sampler.harvest import main
    common = ['--hands', 'barrett', '--objects', OBJECT, 'ycb+apple', '--n', '4', '--steps', '4']
    assert main(common + ['--root', str(tmp_path / 'serial')]) == 0
    assert main(common + ['--root', str(tmp_path / 'dask'), '--scheduler', 'dask', '--workers', '2']) == 0
    shards = sorted(p.relative_to(tmp_path / 'serial') for p in (tmp_path / 'serial').glob('*/*.npz'))
    assert len(shards) == 2
    for shard in shards:
        serial, on_dask = GraspSet.load(tmp_path / 'serial' / shard), GraspSet.load(tmp_path / 'dask' / shard)
        np.testing.assert_array_equal(serial.theta, on_dask.theta)
        np.testing.assert_array_equal(serial.extras['physics_penetration_m'],
                                      on_dask.extras['physics_penetration_m'])
        timings = ('seconds', 'sampling_s')
        assert {k: v for k, v in read_metadata(tmp_path / 'serial' / shard).items() if k not in timings} == \
            {k: v for k, v in read_metadata(tmp_path / 'dask' / shard).items() if k not in timings}
