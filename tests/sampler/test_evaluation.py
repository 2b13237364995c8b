"""The paper's metrics as the evaluation harness computes them, on results with known answers."""
import numpy as np

from dexgrasp_sampler.evaluation import hand_metrics, markdown_table, mean_metrics, ObjectResult, report, save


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
