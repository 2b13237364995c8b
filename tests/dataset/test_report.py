"""dataset_report counts valid grasps, yield and diversity from the shards it is given."""
import numpy as np

from dexgrasp_dataset import report
from dexgrasp_dataset.dataset import rebuild_index, write_shard
from test_dataset_format import _random_grasps


def test_report_figures_come_from_the_shards(tmp_path):
    root = tmp_path / 'data'
    grasps = _random_grasps(n=6)
    grasps.extras['valid'] = np.array([True, True, False, True, False, False])
    grasps.extras['physics_penetration_m'] = np.array([0.001, 0.003, 0.0, 0.025, 0.0, 0.0])  # one too deep
    grasps.extras['physics_validated'] = np.ones(6, dtype=bool)
    write_shard(root, grasps, {'hand': 'allegro', 'object': grasps.object_name, 'split': 'train', 'seed': 0,
                               'n_tried': 6, 'n_valid': 3, 'validated': True, 'seconds': 36.0})
    rebuild_index(root)
    summaries = report.hand_summaries(root)
    assert dict(summaries['allegro']['objects']) == {'contactdb+cube_small': [3, 6, 2]}
    assert report.main(['--root', str(root), '--out', str(tmp_path / 'report')]) == 0
    text = (tmp_path / 'report' / 'report.md').read_text()
    expected_diversity = grasps.theta[grasps.extras['valid']].std(axis=0).mean()
    row = f'| Allegro | 1 + 0 | 3 | 2 | 6 | 50.0 | 300 | {expected_diversity:.3f} | 3.0 / 20.6 | 2 | 98 | 0 |'
    assert row in text
    assert '| contactdb+cube_small | train | 3 | 2 | 6 | 98 |' in text
    assert ('All hands: 2 kept grasps on training objects, 98 missing to 100 per (hand, training object) '
            'pair; the fullest pair has 2 (allegro, contactdb+cube_small).') in text
    assert (tmp_path / 'report' / 'allegro_penetration.png').exists()
    assert 'On disk: 0.0 MB in 2 files (1 shards, 0.0 MB; index and configs 0.0 MB)' in text
    # 2 kept in 36 s: the 98 missing take 98 * 18 s = 0.49 h
    assert 'To the target: about 0.5 CPU-hours' in text and '(Allegro 0.5);' in text
    assert (tmp_path / 'report' / 'gallery' / 'allegro_flexion.png').exists()
    assert '![allegro flexion](gallery/allegro_flexion.png)' in text
    assert '| Allegro | flexion | 3 | 6 | 50.0 | 300 |' in text            # shards without a mode: flexion


def test_report_splits_yield_by_grasp_mode(tmp_path):
    root = tmp_path / 'data'
    for seed, (mode, n_valid) in enumerate([('flexion', 1), ('scissor', 4)]):
        grasps = _random_grasps('robotiq_3finger', n=4, seed=seed)
        grasps.extras.update(valid=np.arange(4) < n_valid, physics_penetration_m=np.zeros(4),
                             physics_validated=np.ones(4, dtype=bool))
        write_shard(root, grasps, {'hand': 'robotiq_3finger', 'object': grasps.object_name, 'split': 'train',
                                   'seed': seed, 'grasp_mode': mode, 'n_tried': 4, 'n_valid': n_valid,
                                   'validated': True, 'seconds': 18.0})
    rebuild_index(root)
    text = report.markdown(report.hand_summaries(root), root)
    assert '| Robotiq-3F | flexion | 1 | 4 | 25.0 | 200 |' in text
    assert '| Robotiq-3F | scissor | 4 | 4 | 100.0 | 800 |' in text


def test_report_names_the_pairs_more_seeds_will_not_fill(tmp_path):
    root = tmp_path / 'data'
    # barrett keeps 1 of 100, shadowhand none (all 4 valid grasps too deep), allegro 4 of 100: enough.
    for seed, (hand, n_valid, depth_m) in enumerate([('barrett', 1, 0.0), ('shadowhand', 4, 0.02),
                                                     ('allegro', 4, 0.0)]):
        grasps = _random_grasps(hand, n=4, seed=seed)
        grasps.extras.update(valid=np.arange(4) < n_valid, physics_penetration_m=np.full(4, depth_m),
                             physics_validated=np.ones(4, dtype=bool))
        write_shard(root, grasps, {'hand': hand, 'object': grasps.object_name, 'split': 'train', 'seed': seed,
                                   'n_tried': 100, 'n_valid': n_valid, 'validated': True, 'seconds': 18.0})
    rebuild_index(root)
    summaries = report.hand_summaries(root)
    assert report.starved_pairs(summaries) == [('barrett', 'contactdb+cube_small', {'flexion': (1, 100)}),
                                               ('shadowhand', 'contactdb+cube_small', {'flexion': (0, 100)})]
    text = report.markdown(summaries, root)
    assert ('Starved training pairs (2): short of 100 and, in every grasp mode tried, fewer than 2 % of at '
            'least 64 candidates kept (all synthesis configs together; `synthesize_grasps --min-yield` '
            'judges each config on its own and gives a new one a trial); more seeds of these configs will '
            'not fill them: barrett/contactdb+cube_small (flexion 1/100), shadowhand/contactdb+cube_small '
            '(flexion 0/100)') in text


def test_backends_are_compared_on_the_pairs_made_both_ways():
    def shard(name, n_valid, seconds, **extra):
        return dict(hand='allegro', object=name, validated=True, n_valid=n_valid, n_tried=16, seconds=seconds,
                    **extra)
    shards = [shard('a', 2, 36, config_tag='t'), shard('a', 4, 18, config_tag='t', torch_compile=True),
              shard('b', 9, 9, config_tag='t'),                                                  # eager only
              shard('a', 16, 9, config_tag='u', torch_compile=True)]           # no eager shard of config u
    table = report.backend_table(shards)
    assert '| Allegro | flexion | t | 2 / 16 (12.5 %) | 200 | 4 / 16 (25.0 %) | 800 |' in table
    assert not any('| u |' in line for line in table)
    assert report.backend_table(shards[:1]) == []


def test_configs_are_listed_with_their_steps_and_hand_points():
    from dexgrasp_dataset.config import SynthesisConfig
    from dexgrasp_dataset.dataset import PairCount
    old = SynthesisConfig().to_dict()
    del old['hand_point_subset']                               # written before the setting existed
    new = SynthesisConfig().with_steps(2000)
    straddled = SynthesisConfig(init_straddle_depth_m=0.03)
    configs = {'old': old, new.tag(): new.to_dict(), straddled.tag(): straddled.to_dict()}
    count = PairCount(kept=7, configs={('flexion', 'old'): [3, 32], ('flexion', new.tag()): [4, 16],
                                       ('flexion', straddled.tag()): [1, 16]})
    table = report.config_table({'barrett': {'pair_counts': {'contactdb+mug': count}}}, configs)
    assert '| Barrett | flexion | old | 500 | leading | all | 3 / 32 (9.4 %) |' in table
    assert f'| Barrett | flexion | {new.tag()} | 2000 | even | all | 4 / 16 (25.0 %) |' in table
    assert f'| Barrett | flexion | {straddled.tag()} | 500 | even | straddle 3 cm | 1 / 16 (6.2 %) |' in table


def test_target_line_says_when_only_starved_pairs_are_short():
    assert report._target_line({'ezgripper': 0.0, 'shadowhand': 0.0}, 292) == (
        'To the target: every pair short of it is starved; they hold all 292 missing grasps, which more '
        'seeds of these configs will not fill.')
    assert report._target_line({'allegro': 0.5}, 0).startswith('To the target: about 0.5 CPU-hours')
    assert report._target_line({'allegro': 0.0}, 0) == (
        'To the target: reached; every (hand, training object) pair holds at least 100 kept grasps.')
    assert report._starved_line([]).startswith('Starved training pairs: none (short of 100')
