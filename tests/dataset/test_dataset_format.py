"""The dataset format round-trips, unvalidated grasps are never valid, and the command resumes."""
import json

import numpy as np
import pytest
import torch

from dexgrasp_hands.grasp_set import GraspSet, read_metadata

from dexgrasp_dataset import cli, migrate
from dexgrasp_dataset.config import SynthesisConfig
from dexgrasp_dataset.dataset import DISTINCT_TOLERANCE, distinct_mask, load_dataset, load_grasp_sets, \
    pair_counts, read_index, rebuild_index, shard_done, shard_kept_alone, unused_seeds, write_shard
from dexgrasp_dataset.synthesis import cached_hand_model
from dexgrasp_dataset.validation import validate


def _random_grasps(hand='allegro', n=5, seed=0):
    model = cached_hand_model(hand, 1024)
    rng = np.random.default_rng(seed)
    angles = torch.as_tensor(rng.uniform(-1, 1, (n, 3)))
    import pytorch_kinematics as pk
    rotation = pk.euler_angles_to_matrix(angles, 'XYZ').numpy()
    extras = {'energy': rng.uniform(size=n).astype(np.float32), 'penetration_m': np.zeros(n, np.float32),
              'contact_distance_m': np.zeros(n, np.float32), 'candidate_ok': np.arange(n) % 2 == 0}
    theta = model.random_theta(n, torch.Generator().manual_seed(seed)).numpy()
    return GraspSet(hand, rotation, rng.normal(size=(n, 3)) * 0.1, theta, 'contactdb+cube_small', 'object',
                    extras)


def _metadata(grasps, validated):
    return {'hand': grasps.hand, 'object': grasps.object_name, 'split': 'train', 'seed': 0,
            'n_tried': len(grasps), 'validated': validated}


def test_unvalidated_grasps_are_flagged_and_never_valid(monkeypatch):
    monkeypatch.setattr('dexgrasp_dataset.validation.find_validator', lambda: None)
    flagged = validate(_random_grasps(), 'contactdb+cube_small')
    assert not flagged.extras['physics_validated'].any()
    assert 'valid' not in flagged.extras


def test_validator_results_are_stored():
    def fake_validator(grasps, object_name):
        n = len(grasps)
        extras = dict(valid=np.arange(n) < 2, displacement_m=np.zeros((n, 6)),
                      penetration_m=np.ones(n) * 1e-3)
        return GraspSet(grasps.hand, grasps.rotation, grasps.translation, grasps.theta, object_name, '',
                        extras)
    checked = validate(_random_grasps(), 'contactdb+cube_small', validator=fake_validator)
    assert checked.extras['valid'].tolist() == [True, True, False, False, False]
    assert checked.extras['physics_validated'].all()
    assert checked.extras['displacement_m'].shape == (5, 6)


def test_shards_round_trip_through_the_loader(tmp_path):
    grasps = validate(_random_grasps(), 'contactdb+cube_small',
                      validator=lambda g, o: GraspSet(g.hand, g.rotation, g.translation, g.theta, o, '', {
                          'valid': np.array([1, 0, 1, 1, 0], bool), 'displacement_m': np.zeros((5, 6))}))
    path = write_shard(tmp_path, grasps, _metadata(grasps, True))
    assert len(GraspSet.load(path)) == 3                               # the failed candidates are not stored
    assert read_metadata(path)['n_tried'] == 5 and read_metadata(path)['file'] == 'allegro/' + path.name
    unvalidated = _random_grasps('ezgripper', 4, seed=3)
    unvalidated.extras['physics_validated'] = np.zeros(4, bool)
    write_shard(tmp_path, unvalidated, _metadata(unvalidated, False))
    assert shard_done(tmp_path, 'allegro', 'contactdb+cube_small', 0)
    assert not shard_done(tmp_path, 'allegro', 'contactdb+cube_small', 1)
    index = rebuild_index(tmp_path)
    assert read_index(tmp_path) == index and len(index['shards']) == 2
    dataset = load_dataset(tmp_path)
    assert len(dataset) == 3 and set(dataset.hand_class) == {3}
    keep = np.array([1, 0, 1, 1, 0], bool)
    expected_t = np.einsum('nji,nj->ni', grasps.rotation[keep], grasps.translation[keep])   # R^T t
    np.testing.assert_allclose(dataset.h[:, :3], expected_t, atol=1e-9)
    np.testing.assert_allclose(dataset.h[:, 3:19], grasps.theta[keep], atol=1e-9)
    assert (dataset.h[:, 19:] == 0).all() and dataset.mask[0].sum() == 3 + 16
    np.testing.assert_allclose(dataset.rotation, grasps.rotation[keep])
    with_dev = load_dataset(tmp_path, include_unvalidated=True)
    assert len(with_dev) == 3 + 2                                      # ezgripper: candidate_ok rows
    assert len(load_grasp_sets(tmp_path, hands=['ezgripper'])) == 0
    bad = json.loads((tmp_path / 'index.json').read_text())
    bad['version'] = 99
    (tmp_path / 'index.json').write_text(json.dumps(bad))
    with pytest.raises(ValueError, match='version 99'):
        read_index(tmp_path)


def _all_valid(grasps):
    return validate(grasps, grasps.object_name, validator=lambda g, o: GraspSet(
        g.hand, g.rotation, g.translation, g.theta, o, '', {'valid': np.ones(len(g), bool),
                                                            'displacement_m': np.zeros((len(g), 6))}))


def _perturbed(grasps, index, translation_m=0.0, joint_rad=0.0):
    moved = grasps.subset([index])
    moved.translation[:] += translation_m
    moved.theta[:] += joint_rad
    return moved


def test_repeated_grasps_count_once_within_and_across_shards(tmp_path):
    grasps = _random_grasps(n=4)
    slack = 0.5                      # half a tolerance: the same grasp; one and a half: another grasp
    near = _perturbed(grasps, 1, slack * DISTINCT_TOLERANCE.translation_m / np.sqrt(3),
                      slack * DISTINCT_TOLERANCE.joint_rad)
    far = _perturbed(grasps, 2, joint_rad=(1 + slack) * DISTINCT_TOLERANCE.joint_rad)
    first = GraspSet.concatenate([grasps, near, far])
    assert distinct_mask(first).tolist() == [True] * 4 + [False, True]
    write_shard(tmp_path, _all_valid(first), _metadata(first, True))
    second = GraspSet.concatenate([_perturbed(grasps, 3, translation_m=0.002), _random_grasps(n=2, seed=9)])
    write_shard(tmp_path, _all_valid(second), dict(_metadata(second, True), seed=1))
    rebuild_index(tmp_path)
    assert [len(s) for s in load_grasp_sets(tmp_path)] == [5, 2]       # seed 1 repeats grasp 3 of seed 0
    assert [len(s) for s in load_grasp_sets(tmp_path, distinct=False)] == [6, 3]
    assert len(load_dataset(tmp_path)) == 7


def test_command_makes_a_shard_and_resumes(tmp_path, capsys):
    args = ['--hands', 'ezgripper', '--objects', 'contactdb+cube_small', '--batch-size', '2', '--steps', '2',
            '--out', str(tmp_path)]
    assert cli.main(args) == 0
    assert shard_done(tmp_path, 'ezgripper', 'contactdb+cube_small', 0)
    first = (tmp_path / 'ezgripper' / 'contactdb+cube_small__seed0.npz').read_bytes()
    assert cli.main(args) == 0
    assert '0 shards to make' in capsys.readouterr().err
    assert (tmp_path / 'ezgripper' / 'contactdb+cube_small__seed0.npz').read_bytes() == first
    shard = read_index(tmp_path)['shards'][0]
    assert shard['n_tried'] == 2 and shard['validated'] in (True, False)
    if not shard['validated']:
        assert shard['n_valid'] is None


def test_scissor_shards_sit_beside_flexion_shards(tmp_path, capsys):
    args = ['--mode', 'scissor', '--objects', 'contactdb+cube_small', '--batch-size', '2', '--steps', '2',
            '--out', str(tmp_path)]
    assert cli.main(args) == 0                                    # no --hands: the hands with the mode
    assert '1 shards to make' in capsys.readouterr().err
    assert shard_done(tmp_path, 'robotiq_3finger', 'contactdb+cube_small', 0, 'scissor')
    assert not shard_done(tmp_path, 'robotiq_3finger', 'contactdb+cube_small', 0)
    shard = read_index(tmp_path)['shards'][0]
    assert shard['grasp_mode'] == 'scissor'
    assert read_index(tmp_path)['configs'][shard['config_tag']]['grasp_mode'] == 'scissor'
    shard_path = tmp_path / 'robotiq_3finger' / 'contactdb+cube_small__seed0-scissor.npz'
    assert 'config' not in read_metadata(shard_path)              # written once per tag, beside the index
    config_path = tmp_path / 'configs' / f'{shard["config_tag"]}.json'
    assert json.loads(config_path.read_text())['grasp_mode'] == 'scissor'
    assert shard['file'] == 'robotiq_3finger/contactdb+cube_small__seed0-scissor.npz'
    assert cli.main(['--mode', 'scissor', '--hands', 'allegro', '--out', str(tmp_path)]) == 2
    assert "allegro lack it; hands with it: ['robotiq_3finger']" in capsys.readouterr().err


def test_fill_to_and_min_yield_leave_out_full_and_starved_pairs(tmp_path, capsys):
    full = _all_valid(_random_grasps('ezgripper', n=4, seed=1))
    write_shard(tmp_path, full, dict(_metadata(full, True), n_valid=4))
    starved = validate(_random_grasps('barrett', n=4, seed=2), 'contactdb+cube_small',
                       validator=lambda g, o: GraspSet(g.hand, g.rotation, g.translation, g.theta, o, '', {
                           'valid': np.array([1, 0, 0, 0], bool), 'displacement_m': np.zeros((4, 6))}))
    tag = SynthesisConfig(batch_size=2).with_steps(2).tag()                     # the config run below
    write_shard(tmp_path, starved, dict(_metadata(starved, True), n_valid=1, n_tried=100, config_tag=tag))
    rebuild_index(tmp_path)
    counts = pair_counts(tmp_path)
    assert counts['ezgripper', 'contactdb+cube_small'].kept == 4
    assert counts['barrett', 'contactdb+cube_small'].yield_of('flexion') == (1, 100)
    assert counts['barrett', 'contactdb+cube_small'].yield_of('scissor') == (0, 0)
    assert counts['barrett', 'contactdb+cube_small'].starved('flexion', 0.02, tag)      # 1 kept of 100
    assert not counts['barrett', 'contactdb+cube_small'].starved('flexion', 0.02, 'other')   # untried there
    args = ['--hands', 'ezgripper', 'barrett', '--objects', 'contactdb+cube_small', '--seeds', '1',
            '--batch-size', '2', '--steps', '2', '--out', str(tmp_path)]
    assert cli.main(args + ['--fill-to', '4', '--min-yield', '0.02']) == 0
    err = capsys.readouterr().err
    assert 'left out 1 pairs holding 4 kept grasps: ezgripper/contactdb+cube_small (4)' in err
    assert 'below 0.02 kept per flexion candidate of this config: barrett/contactdb+cube_small (1/100)' in err
    assert '0 shards to make' in err
    assert cli.main(args + ['--fill-to', '5']) == 0                   # ezgripper not full, barrett judged not
    assert '2 shards to make' in capsys.readouterr().err
    assert shard_done(tmp_path, 'ezgripper', 'contactdb+cube_small', 1)
    for bad, named in ((['--fill-to', '0'], '--fill-to 0'), (['--min-yield', '2'], '--min-yield 2.0'),
                       (['--palm-clearance-m', '-0.01'], 'palm clearance -0.01 m')):
        with pytest.raises(SystemExit):
            cli.main(args + bad)
        assert named in capsys.readouterr().err


def test_new_seeds_give_each_pair_its_own_next_unused_seeds(tmp_path, capsys):
    for seed in (0, 1, 3):                                  # ezgripper ran ahead, with a gap at seed 2
        grasps = _random_grasps('ezgripper', n=2, seed=seed)
        write_shard(tmp_path, grasps, dict(_metadata(grasps, False), seed=seed))
    assert unused_seeds(tmp_path, 'ezgripper', 'contactdb+cube_small', 2) == [2, 4]
    assert unused_seeds(tmp_path, 'ezgripper', 'contactdb+cube_small', 1, 'scissor') == [0]
    args = ['--hands', 'ezgripper', 'barrett', '--objects', 'contactdb+cube_small', '--new-seeds', '1',
            '--batch-size', '2', '--steps', '2', '--out', str(tmp_path)]
    assert cli.main(args) == 0
    assert '2 shards to make' in capsys.readouterr().err
    assert shard_done(tmp_path, 'ezgripper', 'contactdb+cube_small', 2)
    assert shard_done(tmp_path, 'barrett', 'contactdb+cube_small', 0)
    for bad, named in ((['--new-seeds', '0'], '--new-seeds 0'), (['--seeds', '5'], 'not allowed with')):
        with pytest.raises(SystemExit):
            cli.main(args + bad)
        assert named in capsys.readouterr().err


def test_a_shard_counts_its_kept_grasps_alone(tmp_path):
    grasps = _random_grasps('ezgripper', n=4, seed=1)
    repeat = _perturbed(grasps, 0, translation_m=0.0005)                # the same grasp as the first one
    shard = _all_valid(GraspSet.concatenate([grasps, repeat]))
    shard.extras['physics_penetration_m'] = np.array([0.0, 0.0, 0.0, 0.02, 0.0])   # one over the 10 mm cap
    write_shard(tmp_path, shard, _metadata(shard, True))
    assert shard_kept_alone(tmp_path, _metadata(shard, True)) == 3
    rebuild_index(tmp_path)
    assert pair_counts(tmp_path)['ezgripper', 'contactdb+cube_small'].kept == 3


@pytest.mark.parametrize('workers', [1, 2])
def test_the_later_seeds_of_a_pair_that_fills_during_the_run_are_left_out(workers):
    jobs = [{'pair': 'a', 'seed': seed} for seed in range(6)] + [{'pair': 'b', 'seed': 0}]
    done = []

    def full(job):                                          # full after two finished shards of its pair
        return sum(finished['pair'] == job['pair'] for finished in done) >= 2

    cli._run_jobs(jobs, workers, done.append, full, run=dict)   # dict(job, in_pool=True): picklable
    seeds_of_a = [job['seed'] for job in done if job['pair'] == 'a']
    assert 2 <= len(seeds_of_a) <= 1 + workers              # the ones in flight when it filled may finish
    assert [job['seed'] for job in done if job['pair'] == 'b'] == [0]


def test_a_run_counts_the_shards_a_killed_run_left_out_of_the_index(tmp_path, capsys):
    full = _all_valid(_random_grasps('ezgripper', n=4, seed=1))
    write_shard(tmp_path, full, dict(_metadata(full, True), n_valid=4))      # no index yet, as after a kill
    assert not (tmp_path / 'index.json').exists()
    assert cli.main(['--hands', 'ezgripper', '--objects', 'contactdb+cube_small', '--seeds', '1',
                     '--batch-size', '2', '--steps', '2', '--out', str(tmp_path), '--fill-to', '4']) == 0
    assert 'left out 1 pairs holding 4 kept grasps' in capsys.readouterr().err


def _write_version_1(root, grasps, metadata):
    """Write a shard as the version 1 code did: a float64 GraspSet file (format 1) and its metadata .json."""
    stem = root / grasps.hand / f'{grasps.object_name}__seed{metadata["seed"]}'
    stem.parent.mkdir(parents=True, exist_ok=True)
    extras = {f'extra_{key}': value for key, value in grasps.extras.items()}
    np.savez_compressed(stem.with_suffix('.npz'), format_version=1, hand=grasps.hand,
                        object_name=grasps.object_name, frame_id=grasps.frame_id, rotation=grasps.rotation,
                        translation=grasps.translation, theta=grasps.theta, **extras)
    metadata = dict(metadata, file=f'{grasps.hand}/{stem.name}.npz', dataset_version=1)
    stem.with_suffix('.json').write_text(json.dumps(metadata))


def test_version_1_roots_are_migrated_in_place_with_the_same_grasps(tmp_path, capsys):
    grasps = validate(_random_grasps(), 'contactdb+cube_small',
                      validator=lambda g, o: GraspSet(g.hand, g.rotation, g.translation, g.theta, o, '', {
                          'valid': np.array([0, 1, 1, 0, 1], bool), 'displacement_m': np.zeros((5, 6))}))
    _write_version_1(tmp_path, grasps, dict(_metadata(grasps, True), n_valid=3, config_tag='old',
                                            config={'k': 2}))                  # the oldest: config inline
    unvalidated = _random_grasps(n=4, seed=3)
    _write_version_1(tmp_path, unvalidated, dict(_metadata(unvalidated, False), seed=1, config_tag='old'))
    with pytest.raises(ValueError, match='2 shards of dataset version 1.*run migrate_dataset'):
        rebuild_index(tmp_path)
    assert cli.main(['--hands', 'allegro', '--objects', 'contactdb+cube_small', '--out', str(tmp_path)]) == 2
    assert 'run migrate_dataset' in capsys.readouterr().err
    assert migrate.main(['--root', str(tmp_path)]) == 0
    assert 'held 9 candidates and now store 7' in capsys.readouterr().err
    assert not list(tmp_path.glob('allegro/*.json'))
    index = read_index(tmp_path)
    assert index['version'] == 2 and index['configs'] == {'old': {'k': 2}} and len(index['shards']) == 2
    (migrated,) = load_grasp_sets(tmp_path)
    np.testing.assert_allclose(migrated.theta, grasps.theta[[1, 2, 4]], atol=1e-6)
    assert len(load_dataset(tmp_path, include_unvalidated=True)) == 3 + 2      # candidate_ok rows kept
    assert migrate.main(['--root', str(tmp_path)]) == 0                          # nothing left: a no-op
    assert '0 version 1 shards' in capsys.readouterr().err


def test_compile_without_a_cpp_compiler_is_refused_by_name(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cli, 'cpp_compiler', lambda: None)
    with pytest.raises(SystemExit):
        cli.main(['--hands', 'allegro', '--objects', 'contactdb+cube_small', '--compile',
                  '--out', str(tmp_path)])
    assert '--compile: torch.compile needs a C++ compiler' in capsys.readouterr().err


def test_a_straddle_depth_the_config_refuses_is_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(['--hands', 'ezgripper', '--objects', 'contactdb+cube_small',
                  '--init-straddle-depth-m', '0.2', '--out', str(tmp_path)])
    assert 'straddle depth 0.2 m: give 0 (off) up to 5 cm' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(['--mode', 'scissor', '--objects', 'contactdb+cube_small', '--init-straddle-depth-m', '0.01',
                  '--out', str(tmp_path)])
    assert 'the straddle filter is for flexion starts' in capsys.readouterr().err
