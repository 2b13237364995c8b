"""benchmark_graph's matrix, statistics and report, without a graph (the figures come from the command)."""
import numpy as np

from dexgrasp_selector.graph_benchmark import (Cell, markdown_report, matrix, mug_cloud, percentile, speedups,
                                               summarize)


def test_the_cross_design_runs_the_grid_on_the_first_cloud_and_sweeps_sizes_for_the_first_hand():
    axes = (['allegro', 'barrett'], [16, 64, 256], ['best_first', 'all'], [2048, 1000, 100000])
    cells = matrix(*axes, 'cross')
    assert len(cells) == 2 * 3 * 2 + 2 * 2
    assert {c.cloud_points for c in cells[:12]} == {2048}
    assert {(c.hand, c.candidates) for c in cells[12:]} == {('allegro', 64)}
    full = matrix(*axes, 'full')
    assert len(full) == 3 * 2 * 3 * 2 and len({c.key for c in full}) == len(full)


def test_the_mug_at_any_size_is_the_same_object():
    shipped, dense = mug_cloud(2048), mug_cloud(10000)
    assert shipped.shape == (2048, 3) and dense.shape == (10000, 3)
    np.testing.assert_allclose(np.ptp(dense, axis=0), np.ptp(shipped, axis=0), atol=0.003)


def test_percentiles_are_nearest_rank():
    values = [5.0, 1.0, 3.0, 2.0, 4.0]
    assert (percentile(values, 50), percentile(values, 95), percentile(values, 0)) == (3.0, 5.0, 1.0)
    assert np.isnan(percentile([], 50))


def _plan(wall_s, validate_s):
    stages = {'sample': 0.1, 'segment': 0.05, 'validate': validate_s, 'select': 0.01, 'total': wall_s}
    return {'wall_s': wall_s, 'success': True, 'seed': 0, 'validated': 8, 'message': 'ok', 'stages': stages}


def test_a_report_has_every_section_and_the_speed_up_of_each_pair():
    fast = summarize(Cell('allegro', 64, 'best_first', 2048), [_plan(1.0, 0.5), _plan(1.2, 0.6)])
    slow = summarize(Cell('allegro', 64, 'all', 2048), [_plan(4.0, 3.5), _plan(5.0, 4.0)])
    assert fast['p50_s'] == 1.0 and fast['p95_s'] == 1.2 and slow['stage_medians_s']['validate'] == 3.75
    assert speedups([fast, slow])[0]['speedup'] == 4.0
    memory = {'node': {'hwm_mb': 800.0, 'rss_mb': 700.0}, 'children': [], 'total_hwm_mb': 800.0,
              'total_rss_mb': 700.0}
    report = {'started': 'now', 'machine': '2 cores', 'command': 'benchmark_graph', 'imports': {},
              'ready_s': {'selector_node': {'listed_s': 4.0, 'answers_s': 4.1}},
              'warmups': [{'hand': 'allegro', 'cloud_points': 2048, 'plan': _plan(4.0, 3.0)}],
              'cells': [fast, slow], 'memory_end': {'selector_node': memory},
              'steady': {'hand': 'allegro', 'candidates': 64, 'plans': 20, 'p50_s': 1.0, 'p95_s': 1.2,
                         'samples': [{'plans': 10, 'rss_mb': {'selector_node': 700.0}},
                                     {'plans': 20, 'rss_mb': {'selector_node': 701.0}}]}}
    text = markdown_report(report)
    for heading in ('Start-up', 'First plan', 'Plans', 'best-first against all', 'Peak memory', 'Steady'):
        assert f'## {heading}' in text
    assert '| allegro | 64 | 2048 | 1.00 | 4.00 | 4.0x |' in text and '| +1 |' in text
