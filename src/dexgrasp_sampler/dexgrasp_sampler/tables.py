"""evaluation_table: one table (Markdown, JSON, bar plots) from the results of several evaluations.

The paper's Table 1 compares ablations and Table 2 diffusion lengths; each row here is one
``evaluate_sampler`` run (its ``results.json``), so rows can be made on different days or machines and
put side by side. A row's name can be given as ``name=path``; otherwise the evaluation's own name is used.
Rows evaluated with different protocols (objects, grasps per object, physics settings) are refused, since
their numbers do not compare.
"""
import argparse
import json
from pathlib import Path
import sys

from .evaluation import EvaluationReport, HandMetrics, markdown_table, Metric, save

# Settings that must agree between rows for their numbers to compare.
COMPARED_SETTINGS = ('n_per_object', 'objects', 'seed', 'protocol', 'clouds')
SETTING_DEFAULTS = {'clouds': 'full'}      # what rows made before a setting existed ran with


def _hand_metrics(values: dict) -> HandMetrics:
    metrics = {key: Metric(**values[key]) for key in ('success_pct', 'diversity_rad', 'collision_mm')}
    clean = values.get('clean_success_pct')        # None in reports made before clean success existed
    return HandMetrics(**metrics, clean_success_pct=Metric(**clean) if clean else None,
                       samples=values.get('samples', 0), successes=values.get('successes', 0),
                       clean_successes=values.get('clean_successes', 0))


def report_from_dict(values: dict) -> EvaluationReport:
    """Rebuild an EvaluationReport from its JSON form (``dataclasses.asdict``)."""
    per_hand = {hand: _hand_metrics(m) for hand, m in values['per_hand'].items()}
    mean = _hand_metrics(values['mean'])
    return EvaluationReport(values['model'], per_hand, mean, values.get('settings', {}),
                            values.get('per_pair', {}))       # none in reports made before it


def load_rows(specs: list) -> list:
    """Read ``[name=]path`` specs (each a results.json with one or more reports) into named reports."""
    rows = []
    for spec in specs:
        name, _, path = spec.rpartition('=') if '=' in spec else ('', '', spec)
        for values in json.loads(Path(path).read_text()):
            report = report_from_dict(values)
            report.model = name or report.model
            rows.append(report)
    return rows


def check_comparable(rows: list) -> None:
    """Raise ValueError naming the first setting on which two rows differ."""
    for key in COMPARED_SETTINGS:
        seen = {json.dumps(row.settings.get(key, SETTING_DEFAULTS.get(key)), sort_keys=True) for row in rows}
        if len(seen) > 1:
            raise ValueError(f'rows differ in {key!r} ({sorted(seen)}): their numbers do not compare')


def main(argv=None) -> int:
    """Merge evaluations into one table."""
    parser = argparse.ArgumentParser(prog='evaluation_table', description=__doc__.split('\n')[0])
    parser.add_argument('results', nargs='+', help='[name=]path/to/results.json, one per row (in order)')
    parser.add_argument('--out', type=Path, required=True, help='folder for results.json, table.md, PNG')
    parser.add_argument('--allow-different-settings', action='store_true')
    args = parser.parse_args(argv)
    rows = load_rows(args.results)
    if not args.allow_different_settings:
        try:
            check_comparable(rows)
        except ValueError as error:
            print(f'evaluation_table: {error}', file=sys.stderr)
            return 2
    save(rows, args.out)
    print(markdown_table(rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
