"""The paper's metrics as the evaluation harness computes them, on results with known answers."""
import numpy as np

from dexgrasp_sampler.evaluation import hand_metrics, markdown_table, mean_metrics, ObjectResult, \
    paper_hands_mean, report, save


def _result(valid, theta, depth_m, hand='allegro', name='contactdb+apple'):
    return ObjectResult(hand, name, np.asarray(valid, dtype=bool), np.asarray(theta, dtype=float),
                        np.asarray(depth_m, dtype=float))


def test_success_diversity_and_collision_follow_their_definitions():
    theta = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0], [9.0, 9.0]])
    result = _result([True, True, True, False], theta, [0.001, 0.002, 0.003, 0.05])
    metrics = hand_metrics([result], bootstrap=200)
    assert metrics.success_pct.value == 75.0
    assert np.isclose(metrics.diversity_rad.value, np.std([0.0, 1.0, 2.0]) / 2)   # mean over the two joints
    assert np.isclose(metrics.collision_mm.value, 2.0)                          # failed grasp not counted
    assert metrics.success_pct.low <= 75.0 <= metrics.success_pct.high
    assert (metrics.samples, metrics.successes) == (4, 3)


def test_bootstrap_interval_narrows_with_more_samples():
    rng = np.random.default_rng(0)
    small = hand_metrics([_result(rng.random(40) < 0.5, rng.normal(size=(40, 3)), np.zeros(40))], 300)
    large = hand_metrics([_result(rng.random(4000) < 0.5, rng.normal(size=(4000, 3)), np.zeros(4000))], 300)
    width = lambda m: m.success_pct.high - m.success_pct.low  # noqa: E731
    assert width(large) < width(small) / 5


def test_mean_over_hands_and_report_files(tmp_path):
    results = [_result([True, False], [[0.0], [1.0]], [0.0, 0.0], hand='allegro'),
               _result([True, True], [[0.0], [2.0]], [0.001, 0.003], hand='barrett')]
    evaluation = report('fullset', results, {'n_per_object': 2}, bootstrap=50)
    assert evaluation.mean.success_pct.value == 75.0
    assert mean_metrics(evaluation.per_hand).samples == 4
    save([evaluation], tmp_path)
    table = (tmp_path / 'table.md').read_text()
    assert table.startswith('| model | Allegro Succ. %') and '| fullset | 50.00' in table
    assert (tmp_path / 'metrics.png').stat().st_size > 10000
    assert 'paper fullset' in markdown_table([evaluation])
    assert "paper's 4 hands" not in table                     # two hands: the mean is all there is


def test_every_hand_and_object_pair_is_reported_and_a_pair_at_zero_stands_out(tmp_path):
    """Issue 30's goal 'no (hand, object) pair at 0' needs the pairs, not only the hand means."""
    from dexgrasp_sampler.tables import report_from_dict
    import json
    results = [_result([True, True, False, False], np.zeros((4, 1)), [0.001, 0.02, 0.0, 0.0], name='a'),
               _result([False] * 4, np.zeros((4, 1)), np.zeros(4), name='b')]
    evaluation = report('fullset', results, {}, bootstrap=20)
    assert evaluation.per_pair == {'allegro': {'a': [2, 1, 4], 'b': [0, 0, 4]}}
    save([evaluation], tmp_path)
    pairs = (tmp_path / 'pairs.md').read_text()
    assert '| a | 50 (25) |' in pairs and '| b | **0 (0)** |' in pairs and '1 of 2 (hand, object)' in pairs
    loaded = report_from_dict(json.loads((tmp_path / 'results.json').read_text())[0])
    assert loaded.per_pair == evaluation.per_pair


def test_the_table_adds_the_mean_over_the_papers_four_hands_when_robotiq_is_in_it():
    hands = {'ezgripper': [True, True], 'barrett': [True, False], 'robotiq_3finger': [False, False],
             'allegro': [True, False], 'shadowhand': [False, False]}
    results = [_result(valid, [[0.0], [1.0]], [0.0, 0.0], hand=hand) for hand, valid in hands.items()]
    evaluation = report('fullset', results, {}, bootstrap=20)
    assert evaluation.mean.success_pct.value == 40.0
    assert paper_hands_mean(evaluation).success_pct.value == 50.0
    header, _, row, paper = markdown_table([evaluation]).split('\n')
    assert header.endswith("| Mean Succ. % | Clean % | Div. rad | Col. mm "
                           "| Mean of the paper's 4 hands Succ. % | Clean % | Div. rad | Col. mm |")
    assert row.split(' | ')[-8].startswith('40.00') and row.split(' | ')[-4].startswith('50.00')
    assert paper.endswith('| – | – | – | – | 44.73 | – | 0.214 | 15.41 |')


def test_a_single_view_cloud_is_one_side_of_the_object_and_the_run_records_it(tmp_path):
    """--clouds single-view (issue 26): the sampler sees one camera view; the judge still the true mesh."""
    import json
    from dexgrasp_hands.camera import BENCHMARK_VIEW_ELEVATION_DEG, orbit_eye
    from dexgrasp_sampler.dataset import single_view_azimuth_deg
    from dexgrasp_sampler.evaluation import evaluation_cloud, main
    name = 'ycb+apple'
    full, view = evaluation_cloud(name, 'full', 2048), evaluation_cloud(name, 'single-view', 2048)
    towards_camera = orbit_eye(single_view_azimuth_deg(name), BENCHMARK_VIEW_ELEVATION_DEG, 1.0)
    centre = full.mean(axis=0)
    assert 300 < len(view) < 4000
    # the view holds the near side: its points lie towards the camera, a full cloud's on both sides
    assert np.mean((view - centre) @ towards_camera > 0) > 0.85
    assert 0.35 < np.mean((full - centre) @ towards_camera > 0) < 0.65
    assert np.array_equal(view, evaluation_cloud(name, 'single-view', 2048))    # the same view every run
    out = tmp_path / 'run'
    assert main(['--hands', 'barrett', '--objects', name, '--n', '4', '--steps', '4', '--bootstrap', '10',
                 '--clouds', 'single-view', '--out', str(out)]) == 0
    assert json.loads((out / 'results.json').read_text())[0]['settings']['clouds'] == 'single-view'
