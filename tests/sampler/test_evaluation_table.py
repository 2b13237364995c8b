"""Evaluations saved apart come back as rows of one table; rows judged differently are refused."""
import pytest

from dexgrasp_sampler import tables
from dexgrasp_sampler.evaluation import report, save
from test_evaluation import _result


def _saved(folder, name, successes, n_per_object=2, **settings):
    results = [_result(successes, [[0.0], [1.0]], [0.0, 0.001], hand='allegro')]
    save([report(name, results, {'n_per_object': n_per_object, 'seed': 0, **settings}, bootstrap=20)], folder)
    return folder / 'results.json'


def test_rows_from_several_evaluations_make_one_table(tmp_path):
    first = _saved(tmp_path / 'a', 'fullset', [True, True])
    second = _saved(tmp_path / 'b', 'pc', [True, False])
    assert tables.main([f'T=100={first}', str(second), '--out', str(tmp_path / 'table')]) == 0
    table = (tmp_path / 'table' / 'table.md').read_text()
    assert '| T=100 | 100.00' in table and '| pc | 50.00' in table
    rows = tables.load_rows([str(tmp_path / 'table' / 'results.json')])
    assert [row.model for row in rows] == ['T=100', 'pc']
    assert rows[1].per_hand['allegro'].success_pct.value == 50.0


def test_rows_with_different_protocols_are_refused(tmp_path, capsys):
    first = _saved(tmp_path / 'a', 'fullset', [True, True], n_per_object=2)
    second = _saved(tmp_path / 'b', 'pc', [True, False], n_per_object=64)
    assert tables.main([str(first), str(second), '--out', str(tmp_path / 'table')]) == 2
    assert "differ in 'n_per_object'" in capsys.readouterr().err
    with pytest.raises(ValueError):
        tables.check_comparable(tables.load_rows([str(first), str(second)]))


def test_a_single_view_row_does_not_pass_for_a_full_cloud_row(tmp_path, capsys):
    """Rows from before --clouds existed ran on full clouds: they compare with 'full', not 'single-view'."""
    old = _saved(tmp_path / 'a', 'fullset', [True, True])
    full = _saved(tmp_path / 'b', 'fullset', [True, False], clouds='full')
    view = _saved(tmp_path / 'c', 'fullset', [True, False], clouds='single-view')
    tables.check_comparable(tables.load_rows([str(old), str(full)]))
    assert tables.main([str(old), str(view), '--out', str(tmp_path / 'table')]) == 2
    assert "differ in 'clouds'" in capsys.readouterr().err


def _baseline_checkpoint(hand, out):
    from dataclasses import replace

    from conftest import synthetic_grasp_sets, tiny_config
    from dexgrasp_sampler.config import ablation_config
    from dexgrasp_sampler.dataset import build_training_data
    from dexgrasp_sampler.workspace import train
    sets = [s for s in synthetic_grasp_sets() if s.hand == hand]
    data = build_training_data(sets, 256, 0, {'source': 'synthetic test grasps'})
    fullset = tiny_config(n_iterations=3, hands=(hand,))
    config = ablation_config('baseline', fullset.model, fullset.diffusion, replace(fullset.train))
    return train(config, out, data=data, progress=False)['final']


def test_baseline_is_one_checkpoint_per_hand(tmp_path):
    from dexgrasp_sampler.evaluation import _samplers_by_hand
    ezgripper = _baseline_checkpoint('ezgripper', tmp_path / 'ezgripper')
    barrett = _baseline_checkpoint('barrett', tmp_path / 'barrett')
    by_hand = _samplers_by_hand([ezgripper, barrett])
    assert sorted(by_hand) == ['barrett', 'ezgripper']
    assert by_hand['ezgripper'].checkpoint.parent.name == 'ezgripper'
    with pytest.raises(ValueError, match='ezgripper is served by'):
        _samplers_by_hand([ezgripper, ezgripper])
