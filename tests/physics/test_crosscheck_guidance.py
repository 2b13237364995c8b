"""crosscheck_reconstruction --guidance: rows record the guidance, resume by it, and the report pairs it."""
from dataclasses import asdict
import json
from types import SimpleNamespace

import numpy as np

from dexgrasp_physics.crosscheck_reconstruction import (_arguments, _report, guidance_label, markdown_table,
                                                        merge_rows, paired, pooled, read_rows, Row,
                                                        select_guidance, summarize)
from dexgrasp_sampler.guidance import GuidanceConfig, guidance_from_arguments


def _row(view, hand, model, truth, judged, guidance='none', depth=None):
    row = Row('contactdb+mug', view, hand, model, f'{model}:x', 100, list(truth), list(judged), 1.0, 0.5,
              guidance=guidance)
    row.model_penetration_mm = list(depth) if depth is not None else [10.0] * len(truth)
    return row


def test_labels_name_the_mode_and_only_the_settings_that_differ():
    assert guidance_label(GuidanceConfig()) == 'none'
    assert guidance_label(GuidanceConfig(refine_steps=7)) == 'none'           # unguided: settings do nothing
    assert guidance_label(GuidanceConfig(mode='guided+refine')) == 'guided+refine'
    assert guidance_label(GuidanceConfig(mode='refine', refine_steps=5, margin_m=0.002)) == \
        'refine(refine_steps=5,margin_m=0.002)'
    args = _arguments(['--guidance', 'guided+refine'])
    assert guidance_label(guidance_from_arguments(args)) == 'guided+refine'
    assert _arguments([]).guidance == 'none'                                    # the default run is unguided


def test_rows_made_before_read_as_unguided_and_guidance_is_part_of_the_key(tmp_path):
    old = asdict(_row('full', 'allegro', 'voxels', [1, 0], [1, 1]))
    del old['guidance'], old['truth_penetration_mm']                            # a row of the first runs
    path = tmp_path / 'rows.jsonl'
    guided = _row('full', 'allegro', 'voxels', [1, 0], [1, 0], guidance='guided+refine')
    path.write_text(json.dumps(old) + '\n' + json.dumps(asdict(guided)) + '\n')
    rows = read_rows(path)
    assert [r.guidance for r in rows] == ['none', 'guided+refine']
    assert rows[0].key != rows[1].key and rows[0].key[:4] == rows[1].key[:4]
    assert len(merge_rows(rows, read_rows(path))) == 2                          # the same file twice: once


def test_report_pairs_guidances_on_the_same_clouds_and_keeps_the_plain_table():
    rows = [_row('full', 'allegro', 'voxels', [1, 1, 0, 0], [1, 1, 1, 1], depth=[12, 12, 12, 12]),
            _row('full', 'allegro', 'voxels', [1, 1, 0, 0], [1, 1, 0, 0], 'guided+refine', [4, 4, 4, 4]),
            _row('view0', 'allegro', 'voxels', [1, 0], [1, 1]),                 # no guided twin: unpaired
            _row('full', 'shadowhand', 'voxels', [1, 0], [1, 1]),
            _row('full', 'shadowhand', 'voxels', [1, 0], [0, 0], 'guided+refine')]
    both = paired(rows, ['voxels'], ['none', 'guided+refine'])
    assert sorted((r.view, r.hand, r.guidance) for r in both) == sorted(
        (r.view, r.hand, r.guidance) for r in rows if r.view == 'full')
    summary = summarize(both)
    rates = {(s['hand'], s['guidance']): s['false_pass_rate'] for s in summary}
    assert np.isclose(rates[('allegro', 'none')], 0.5) and rates[('allegro', 'guided+refine')] == 0.0
    hands_pooled = pooled(summary)
    assert [p['guidance'] for p in hands_pooled] == ['none', 'guided+refine']      # none first
    assert np.allclose([p['depth_mm'] for p in hands_pooled], [68 / 6, 36 / 6])     # grasp-weighted
    assert [(p['model_valid'], p['false_passes'], p['recall']) for p in hands_pooled] == \
        [(6, 3, 1.0), (2, 0, 2 / 3)]
    table = markdown_table(hands_pooled, guidance_column=True)
    assert '| full (1) | all | voxels | guided+refine | 6 | 3 | 2 | 0 (0 %) | 67 % | 83 % | 6.0 |' in table
    # without a guidance column, the unguided rows give the table of the runs before guidance
    plain = markdown_table(summarize(select_guidance(rows, ['none'])))
    assert plain.splitlines()[0].startswith('| clouds | hand | model | grasps |')
    assert '| full (1) | allegro | voxels | 4 | 2 | 4 | 2 (50 %) | 100 % | 50 % | 1.00 | 0.50 |' in plain


def test_report_reads_other_rows_files_and_writes_a_table_per_comparison(tmp_path):
    unguided, guided = tmp_path / 'old.jsonl', tmp_path / 'rows.jsonl'
    unguided.write_text(json.dumps(asdict(_row('full', 'allegro', 'voxels', [1, 0], [1, 1]))) + '\n')
    guided.write_text(json.dumps(asdict(_row('full', 'allegro', 'voxels', [1, 0], [1, 0],
                                             'guided+refine'))) + '\n')
    args = SimpleNamespace(rows_from=[unguided], paired=True, models=['voxels'], model_threshold_m=None,
                           out=tmp_path)
    assert _report(read_rows(guided), args, guided, ['none', 'guided+refine']) == 0
    table = (tmp_path / 'table_none_vs_guided-refine.md').read_text()
    assert '| guided+refine |' in table and '| none |' in table
    assert (tmp_path / 'crosscheck_none_vs_guided-refine.png').exists()
