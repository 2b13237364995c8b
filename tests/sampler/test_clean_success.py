"""The clean-success metric (issue 30): valid and at most 5 mm deep, on hand-made verdicts."""
import json

import numpy as np
import pytest

from dexgrasp_sampler import tables
from dexgrasp_sampler.evaluation import (CLEAN_PENETRATION_M, clean_successes, hand_metrics, markdown_table,
                                         report, save)
from test_evaluation import _result


def test_clean_success_needs_a_valid_grasp_at_most_5_mm_deep():
    valid = [True, True, True, False, True]
    depth_m = [0.001, 0.0051, 0.005, 0.0, 0.0]
    assert CLEAN_PENETRATION_M == 0.005
    assert clean_successes(valid, depth_m).tolist() == [True, False, True, False, True]
    with pytest.raises(ValueError, match='one of each per grasp'):
        clean_successes([True, False], [0.0])


def test_clean_success_rate_beside_success_and_in_the_mean():
    allegro = _result([True, True, True, False], [[0.0], [1.0], [2.0], [3.0]], [0.001, 0.006, 0.004, 0.0])
    metrics = hand_metrics([allegro], bootstrap=200)
    assert metrics.success_pct.value == 75.0 and metrics.clean_success_pct.value == 50.0
    assert metrics.clean_success_pct.low <= 50.0 <= metrics.clean_success_pct.high
    assert metrics.clean_successes == 2
    barrett = _result([True, False], [[0.0], [1.0]], [0.02, 0.0], hand='barrett')
    evaluation = report('guided', [allegro, barrett], {}, bootstrap=20)
    assert evaluation.per_hand['barrett'].clean_success_pct.value == 0.0       # valid but 20 mm deep
    assert evaluation.mean.clean_success_pct.value == 25.0
    assert evaluation.mean.clean_successes == 2
    header, _, row, paper = markdown_table([evaluation]).split('\n')
    assert '| Allegro Succ. % | Clean % | Div. rad | Col. mm |' in header
    assert row.split(' | ')[1].startswith('75.00') and row.split(' | ')[2].startswith('50.00')
    assert row.split(' | ')[-3].startswith('25.00')
    assert paper.endswith('| 44.73 | – | 0.214 | 15.41 |')


def test_clean_success_survives_the_json_and_older_reports_show_a_dash(tmp_path):
    results = [_result([True, True], [[0.0], [1.0]], [0.001, 0.009], hand='allegro')]
    save([report('new', results, {'n_per_object': 2}, bootstrap=20)], tmp_path / 'new')
    old = json.loads((tmp_path / 'new' / 'results.json').read_text())
    for metrics in [old[0]['mean'], *old[0]['per_hand'].values()]:
        del metrics['clean_success_pct'], metrics['clean_successes']      # as written before issue 30
    old[0]['model'] = 'old'
    (tmp_path / 'old.json').write_text(json.dumps(old))
    rows = tables.load_rows([str(tmp_path / 'new' / 'results.json'), str(tmp_path / 'old.json')])
    assert rows[0].per_hand['allegro'].clean_success_pct.value == 50.0
    assert rows[1].per_hand['allegro'].clean_success_pct is None
    table = markdown_table(rows)
    assert '| new | 100.00 [100.0, 100.0] | 50.00' in table and '| old | 100.00 [100.0, 100.0] | – |' in table
    assert tables.main([str(tmp_path / 'new' / 'results.json'), str(tmp_path / 'old.json'),
                        '--out', str(tmp_path / 'table')]) == 0
    assert np.isclose(json.loads((tmp_path / 'table' / 'results.json').read_text())[0]['mean']
                      ['clean_success_pct']['value'], 50.0)
