"""crosscheck_reconstruction's bookkeeping: the clouds it makes, its rates, its resumable rows file."""
from dataclasses import asdict
import json

import numpy as np
import trimesh

from dexgrasp_physics.crosscheck_reconstruction import (markdown_table, object_clouds, pooled, read_rows,
                                                        Row, summarize)


def _row(view, hand, model, truth, judged, chamfer=1.0, build=0.5):
    return Row('contactdb+mug', view, hand, model, f'{model}:x', 100, list(truth), list(judged), chamfer,
               build)


def test_rates_count_false_passes_over_passes_and_recall_over_true_passes():
    rows = [_row('full', 'allegro', 'voxels', [1, 1, 0, 0, 1], [1, 0, 1, 0, 1]),
            _row('view0', 'allegro', 'voxels', [1, 0, 0, 0], [1, 1, 1, 0]),
            _row('view1', 'allegro', 'voxels', [0, 0], [0, 0])]
    summary = {(s['kind'], s['model']): s for s in summarize(rows)}
    full = summary[('full', 'voxels')]
    assert (full['model_valid'], full['truth_valid'], full['false_passes']) == (3, 3, 1)
    assert np.isclose(full['false_pass_rate'], 1 / 3) and np.isclose(full['recall'], 2 / 3)
    assert np.isclose(full['agreement'], 3 / 5)
    single = summary[('single', 'voxels')]
    assert single['clouds'] == 2 and single['grasps'] == 6
    assert np.isclose(single['false_pass_rate'], 2 / 3) and np.isclose(single['recall'], 1.0)
    both = pooled(summarize(rows + [_row('full', 'shadowhand', 'voxels', [1, 1], [0, 1])]))
    full_all = [p for p in both if p['kind'] == 'full'][0]
    assert (full_all['model_valid'], full_all['false_passes'], full_all['truth_valid']) == (4, 1, 5)
    assert np.isclose(full_all['recall'], 3 / 5)
    table = markdown_table(summarize(rows))
    assert '| full (1) | allegro | voxels | 5 | 3 | 3 | 1 (33 %) | 67 % |' in table


def test_no_passes_give_no_rate_rather_than_zero():
    summary = summarize([_row('full', 'allegro', 'poisson', [0, 0], [0, 0])])[0]
    assert np.isnan(summary['false_pass_rate']) and np.isnan(summary['recall'])
    assert 'n/a' in markdown_table([summary])


def test_rows_file_round_trips(tmp_path):
    path = tmp_path / 'rows.jsonl'
    rows = [_row('full', 'allegro', 'voxels', [1, 0], [1, 1]),
            _row('view0', 'barrett', 'convex-hull', [0], [0])]
    path.write_text(''.join(json.dumps(asdict(r)) + '\n' for r in rows))
    again = read_rows(path)
    assert [r.key for r in again] == [r.key for r in rows]
    assert read_rows(tmp_path / 'missing.jsonl') == []


def test_clouds_are_one_full_and_the_single_views_with_their_cameras():
    mesh = trimesh.creation.box((0.06, 0.08, 0.1))
    clouds = object_clouds(mesh, 512, 2)
    assert [name for name, _, _ in clouds] == ['full', 'view0', 'view1']
    assert clouds[0][2] is None and len(clouds[0][1]) == 512
    for _, points, eye in clouds[1:]:
        assert np.linalg.norm(eye) > 0.4 and len(points) > 200
        on_box = (np.abs(points) < np.array([0.03, 0.04, 0.05]) + 0.006).all(axis=1)
        assert on_box.mean() > 0.98                   # in the object frame, on the box (but a few outliers)
    assert not np.allclose(clouds[1][2], clouds[2][2])                   # two different viewpoints


def test_a_stricter_limit_on_the_model_only_removes_passes():
    row = _row('full', 'allegro', 'voxels', [1, 1, 0, 0], [1, 1, 1, 0])
    row.model_displacement_mm = [2.0, 15.0, 12.0, 300.0]
    row.truth_displacement_mm = [1.0, 1.0, 50.0, 50.0]
    strict = summarize([row], threshold_m=0.01)[0]
    loose = summarize([row])[0]
    assert (loose['model_valid'], loose['false_passes']) == (3, 1)
    assert (strict['model_valid'], strict['false_passes'], strict['recall']) == (1, 0, 0.5)
    assert summarize([row], threshold_m=0.02)[0]['model_valid'] == 3


def test_noise_floor_moves_every_grasp_by_one_millimetre():
    from dexgrasp_hands.grasp_set import GraspSet
    from dexgrasp_physics.crosscheck_reconstruction import shifted
    grasps = GraspSet('allegro', np.repeat(np.eye(3)[None], 5, axis=0), np.zeros((5, 3)), np.zeros((5, 16)))
    moved = shifted(grasps, 0.001, seed=3)
    assert np.allclose(np.linalg.norm(moved.translation - grasps.translation, axis=1), 0.001)
    assert np.array_equal(moved.theta, grasps.theta) and np.allclose(grasps.translation, 0.0)
    assert np.allclose(shifted(grasps, 0.001, seed=3).translation, moved.translation)


def test_paired_keeps_only_clouds_that_every_model_has():
    from dexgrasp_physics.crosscheck_reconstruction import paired
    rows = [_row('full', 'allegro', 'voxels', [1], [1]), _row('full', 'allegro', 'poisson', [1], [0]),
            _row('view0', 'allegro', 'voxels', [1], [1])]
    kept = paired(rows, ['voxels', 'poisson'])
    assert sorted(r.key for r in kept) == sorted(r.key for r in rows[:2])
