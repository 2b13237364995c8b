"""dataset_report: per-hand figures of a grasp dataset, as Markdown with PNG plots.

For each hand: valid grasps per object, optimizer yield (valid / tried), valid grasps per CPU-hour, the
paper's diversity (standard deviation of the joint angles over the valid grasps, mean over joints, rad) and
the distribution of penetration depth of the valid grasps (physics measure, mm), how many of them training
keeps (no deeper than ``MAX_TRAINING_PENETRATION_M``, distinct) and, per training object, how many are
missing to the target of 100, with the totals per hand and over all hands, and the yield and throughput of
each grasp mode (HandSpec: flexion, the Robotiq-3F's scissor pinch) apart. Test objects are listed apart
(reference only, never trained on). Reads ``index.json`` and the shards; writes ``<out>/report.md``,
``<out>/<hand>_penetration.png``, ``<out>/yield.png`` and, per hand and grasp mode, a gallery
``<out>/gallery/<hand>_<mode>.png``: the lowest-energy kept grasp on each of the four training objects with
the most kept grasps.
"""
import argparse
from collections import defaultdict
import math
from pathlib import Path
import sys

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_specs import HAND_NAMES, hand_spec
from .config import SynthesisConfig
from .dataset import DEFAULT_ROOT, DISTINCT_TOLERANCE, kept_shards, MAX_TRAINING_PENETRATION_M, \
    pair_counts, read_index, STARVED_AFTER_TRIED

TARGET_PER_PAIR = 100
STARVED_YIELD = 0.02      # scripts/fill_dataset.sh's --min-yield (flexion and scissor grasps)


def hand_summaries(root: Path) -> dict:
    """Return {hand: {'objects': {name: [valid, tried, kept]}, 'split': {name: split}, 'seconds', ...}}.

    ``kept`` counts the grasps training uses: valid, under the penetration cap, distinct
    (``load_grasp_sets``). Only validated shards count.
    """
    summaries = defaultdict(lambda: {'objects': defaultdict(lambda: [0, 0, 0]), 'split': {}, 'seconds': 0.0,
                                     'theta': [], 'penetration_m': [],
                                     'modes': defaultdict(lambda: [0, 0, 0.0]), 'pair_counts': {},
                                     'object_seconds': defaultdict(float)})
    for shard in read_index(root)['shards']:
        if not shard.get('validated'):
            continue
        summary = summaries[shard['hand']]
        counts = summary['objects'][shard['object']]
        counts[0] += int(shard['n_valid'])
        counts[1] += int(shard['n_tried'])
        summary['seconds'] += float(shard['seconds'])
        summary['object_seconds'][shard['object']] += float(shard['seconds'])
        mode = summary['modes'][shard.get('grasp_mode', 'flexion')]
        mode[0] += int(shard['n_valid'])
        mode[1] += int(shard['n_tried'])
        mode[2] += float(shard['seconds'])
        summary['split'][shard['object']] = shard.get('split', 'train')
        grasps = GraspSet.load(root / shard['file'])
        valid = np.asarray(grasps.extras['valid'], dtype=bool)
        summary['theta'].append(grasps.theta[valid])
        depth = np.asarray(grasps.extras.get('physics_penetration_m', grasps.extras.get('penetration_m')))
        summary['penetration_m'].append(depth[valid])
    for (hand, name), count in pair_counts(root).items():
        summaries[hand]['objects'][name][2] = count.kept
        summaries[hand]['pair_counts'][name] = count
    return summaries


def hours_to_target(summaries: dict, starved: list) -> dict:
    """Return {hand: CPU-hours} the pairs short of the target need at their own rate, starved pairs left out.

    A pair's rate is its kept grasps per second of optimizer time over all its shards (eager and compiled
    together, so the figure is high once compiled shards dominate); a pair with none kept yet gets its
    hand's rate.
    """
    starved_keys = {(hand, name) for hand, name, _ in starved}
    hours = {}
    for hand, summary in summaries.items():
        hand_kept = sum(kept for name, (_, _, kept) in summary['objects'].items()
                        if summary['split'][name] == 'train')
        hand_rate = hand_kept / max(1e-9, sum(summary['object_seconds'][name] for name in summary['objects']
                                              if summary['split'][name] == 'train'))
        seconds = 0.0
        for name, (_, _, kept) in summary['objects'].items():
            if summary['split'][name] != 'train' or kept >= TARGET_PER_PAIR or (hand, name) in starved_keys:
                continue
            rate = kept / summary['object_seconds'][name] if kept else hand_rate
            seconds += (TARGET_PER_PAIR - kept) / max(rate, 1e-9)
        hours[hand] = seconds / 3600
    return hours


def starved_pairs(summaries: dict, min_yield: float = STARVED_YIELD) -> list:
    """Return [(hand, object, {mode: (kept, tried)})]: the training pairs that seeds will not fill.

    They are short of the target and every grasp mode tried on them is starved, all synthesis configs
    together (``PairCount.starved``).
    """
    starved = []
    for hand in [h for h in HAND_NAMES if h in summaries]:
        for name, count in sorted(summaries[hand]['pair_counts'].items()):
            modes = count.modes
            if (summaries[hand]['split'].get(name) == 'train' and count.kept < TARGET_PER_PAIR and modes
                    and all(count.starved(mode, min_yield) for mode in modes)):
                starved.append((hand, name, {mode: tuple(totals) for mode, totals in sorted(modes.items())}))
    return starved


GALLERY_OBJECTS = 4


def gallery_panels(root: Path) -> dict:
    """Return {(hand, mode): [(GraspSet, index)]}: the best kept grasp on the fullest training objects."""
    best, counts = {}, defaultdict(int)
    for shard, grasps in kept_shards(root, split='train'):
        if len(grasps) == 0:
            continue
        key = (shard['hand'], shard.get('grasp_mode', 'flexion'), shard['object'])
        counts[key] += len(grasps)
        i = int(np.argmin(grasps.extras['energy']))
        if key not in best or grasps.extras['energy'][i] < best[key][0].extras['energy'][best[key][1]]:
            best[key] = (grasps, i)
    panels = defaultdict(list)
    for key in sorted(counts, key=lambda key: -counts[key]):
        hand, mode, _ = key
        if len(panels[hand, mode]) < GALLERY_OBJECTS:
            panels[hand, mode].append(best[key])
    return panels


def _galleries(root: Path, out: Path) -> list:
    """Write the per (hand, mode) galleries; return their Markdown image lines."""
    from .gallery import render_panels
    lines = []
    for (hand, mode), panels in sorted(gallery_panels(root).items(),
                                       key=lambda item: (hand_spec(item[0][0]).class_id, item[0][1])):
        path = render_panels(panels, out / 'gallery' / f'{hand}_{mode}.png')
        lines += [f'![{hand} {mode}](gallery/{path.name})', '']
    return lines


def _plots(summaries: dict, out: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    hands = [h for h in HAND_NAMES if h in summaries]
    figure, axis = plt.subplots(figsize=(8, 3.5))
    for i, hand in enumerate(hands):
        objects = summaries[hand]['objects']
        yields = [100.0 * v / max(1, t) for v, t, _ in objects.values()]
        axis.scatter(np.full(len(yields), i) + np.linspace(-0.2, 0.2, len(yields)), yields, s=12)
    axis.set_xticks(range(len(hands)))
    axis.set_xticklabels([hand_spec(h).display_name for h in hands])
    axis.set_ylabel('valid / tried per object (%)')
    axis.set_title('optimizer yield (paper physics protocol)')
    figure.tight_layout()
    figure.savefig(out / 'yield.png', dpi=110)
    plt.close(figure)
    for hand in hands:
        depth_mm = 1000.0 * np.concatenate(summaries[hand]['penetration_m'])
        figure, axis = plt.subplots(figsize=(5, 3))
        axis.hist(depth_mm, bins=30, color='#1f77b4')
        axis.set_xlabel('penetration depth of valid grasps (mm)')
        axis.set_ylabel('grasps')
        axis.set_title(hand_spec(hand).display_name)
        figure.tight_layout()
        figure.savefig(out / f'{hand}_penetration.png', dpi=110)
        plt.close(figure)


def train_progress(summaries: dict) -> dict:
    """Return the kept grasps on training objects against the target of 100 per (hand, object) pair.

    Keys: ``kept`` (all hands), ``missing`` (sum over training pairs of what is short of the target),
    ``fullest`` ((kept, hand, object) of the fullest training pair) and ``per_hand``
    ({hand: (kept, missing, pairs at the target)}).
    """
    per_hand, fullest = {}, (0, '', '')
    for hand, summary in summaries.items():
        train = {name: counts[2] for name, counts in summary['objects'].items()
                 if summary['split'][name] == 'train'}
        per_hand[hand] = (sum(train.values()), sum(max(0, TARGET_PER_PAIR - k) for k in train.values()),
                          sum(k >= TARGET_PER_PAIR for k in train.values()))
        fullest = max([fullest] + [(k, hand, name) for name, k in train.items()])
    kept, missing, _ = (sum(column) for column in zip(*per_hand.values())) if per_hand else (0, 0, 0)
    return {'kept': kept, 'missing': missing, 'fullest': fullest, 'per_hand': per_hand}


def markdown(summaries: dict, root: Path) -> str:
    """Return the report's Markdown: one summary table, then per-hand object tables."""
    lines = [f'# Grasp dataset report ({root})', '',
             f'Training keeps the valid grasps no deeper than {MAX_TRAINING_PENETRATION_M * 1000:g} mm '
             '(`MAX_TRAINING_PENETRATION_M`) and distinct: a grasp within '
             f'{DISTINCT_TOLERANCE.translation_m * 1000:g} mm, '
             f'{math.degrees(DISTINCT_TOLERANCE.rotation_rad):g} deg and '
             f'{DISTINCT_TOLERANCE.joint_rad:g} rad (every joint) of an earlier one of its pair counts once '
             '(`DISTINCT_TOLERANCE`). '
             'Yield and diversity count every valid grasp.', '',
             '| hand | objects (train + test) | valid | kept | tried | yield % | valid / CPU-h | '
             'diversity (rad) | penetration median / p90 (mm) | kept on train objects | '
             f'missing to {TARGET_PER_PAIR} per train pair | train pairs with >= {TARGET_PER_PAIR} kept |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    progress = train_progress(summaries)
    for hand in [h for h in HAND_NAMES if h in summaries]:
        summary = summaries[hand]
        valid = sum(v for v, _, _ in summary['objects'].values())
        kept = sum(k for _, _, k in summary['objects'].values())
        tried = sum(t for _, t, _ in summary['objects'].values())
        n_test = sum(split == 'test' for split in summary['split'].values())
        theta = np.concatenate(summary['theta'])
        depth_mm = 1000.0 * np.concatenate(summary['penetration_m'])
        diversity = float(theta.std(axis=0).mean()) if len(theta) > 1 else float('nan')
        percentiles = np.percentile(depth_mm, [50, 90]) if len(depth_mm) else (np.nan, np.nan)
        per_hour = valid / max(1e-9, summary['seconds']) * 3600
        lines.append(f'| {hand_spec(hand).display_name} | {len(summary["objects"]) - n_test} + {n_test} | '
                     f'{valid} | {kept} | {tried} | '
                     f'{100.0 * valid / max(1, tried):.1f} | {per_hour:.0f} | '
                     f'{diversity:.3f} | {percentiles[0]:.1f} / {percentiles[1]:.1f} | '
                     + ' | '.join(str(count) for count in progress['per_hand'][hand]) + ' |')
    most, most_hand, most_object = progress['fullest']
    lines += ['', f'All hands: {progress["kept"]} kept grasps on training objects, '
              f'{progress["missing"]} missing to {TARGET_PER_PAIR} per (hand, training object) pair; '
              f'the fullest pair has {most} '
              f'({most_hand}, {most_object}).', '']
    starved = starved_pairs(summaries)
    hours = hours_to_target(summaries, starved)
    starved_missing = sum(TARGET_PER_PAIR - summaries[hand]['objects'][name][2] for hand, name, _ in starved)
    lines += [_starved_line(starved), '', _target_line(hours, starved_missing), '',
              _size_line(root), '', '![yield](yield.png)', '']
    lines += _mode_table(summaries)
    index = read_index(root)
    lines += config_table(summaries, index.get('configs', {}))
    lines += backend_table(index['shards'])
    for hand in [h for h in HAND_NAMES if h in summaries]:
        lines += [f'## {hand_spec(hand).display_name}', '',
                  f'| object | split | valid | kept | tried | missing to {TARGET_PER_PAIR} kept |',
                  '|---|---|---|---|---|---|']
        split = summaries[hand]['split']
        for name, (valid, tried, kept) in sorted(summaries[hand]['objects'].items(),
                                                 key=lambda item: (split[item[0]] != 'train', item[0])):
            missing = max(0, TARGET_PER_PAIR - kept) if split[name] == 'train' else '(test)'
            lines.append(f'| {name} | {split[name]} | {valid} | {kept} | {tried} | {missing} |')
        lines += ['', f'![penetration]({hand}_penetration.png)', '']
    return '\n'.join(lines)


SIZE_GOAL_MB = 30.0     # the dataset is committed to git: it has to stay small


def _size_line(root: Path) -> str:
    """Return a line with the dataset's size on disk (apparent bytes), split into shards and the rest."""
    files = [path for path in Path(root).rglob('[!.]*') if path.is_file()]
    shards = [path for path in files if path.suffix == '.npz']
    megabytes = [sum(path.stat().st_size for path in group) / 1e6 for group in (files, shards)]
    return (f'On disk: {megabytes[0]:.1f} MB in {len(files)} files ({len(shards)} shards, '
            f'{megabytes[1]:.1f} MB; index and configs {megabytes[0] - megabytes[1]:.1f} MB); '
            f'the goal is under {SIZE_GOAL_MB:g} MB.')


def _target_line(hours: dict, starved_missing: int) -> str:
    """Say what the target still costs: CPU-hours per hand for the pairs that are not starved."""
    if not any(hours.values()):
        if starved_missing == 0:
            return ('To the target: reached; every (hand, training object) pair holds at least '
                    f'{TARGET_PER_PAIR} kept grasps.')
        return (f'To the target: every pair short of it is starved; they hold all {starved_missing} '
                'missing grasps, which more seeds of these configs will not fill.')
    return (f'To the target: about {sum(hours.values()):.1f} CPU-hours of optimizer time for the pairs '
            'short of it that are not starved, each at its own kept grasps per CPU-hour so far ('
            + ', '.join(f'{hand_spec(hand).display_name} {hours[hand]:.1f}' for hand in HAND_NAMES
                        if hand in hours)
            + f'); the starved pairs hold {starved_missing} of the missing grasps.')


def _starved_rule() -> str:
    """Return what makes a training pair starved, as the report words it."""
    return (f'short of {TARGET_PER_PAIR} and, in every grasp mode tried, fewer than '
            f'{100 * STARVED_YIELD:g} % of at least {STARVED_AFTER_TRIED} candidates kept')


def _starved_line(starved: list) -> str:
    if not starved:
        return f'Starved training pairs: none ({_starved_rule()}).'
    names = []
    for hand, name, modes in starved:
        tries = ', '.join(f'{mode} {kept}/{tried}' for mode, (kept, tried) in modes.items())
        names.append(f'{hand}/{name} ({tries})')
    return (f'Starved training pairs ({len(starved)}): {_starved_rule()} '
            '(all synthesis configs together; `synthesize_grasps --min-yield` judges each config on its own '
            'and gives a new one a trial); more seeds of these configs will not fill them: '
            + ', '.join(names))


def _mode_table(summaries: dict) -> list:
    """Return Markdown lines: valid, tried, yield and valid / CPU-h per (hand, grasp mode)."""
    lines = ['| hand | grasp mode | valid | tried | yield % | valid / CPU-h |', '|---|---|---|---|---|---|']
    for hand in [h for h in HAND_NAMES if h in summaries]:
        for mode, (valid, tried, seconds) in sorted(summaries[hand]['modes'].items()):
            lines.append(f'| {hand_spec(hand).display_name} | {mode} | {valid} | {tried} | '
                         f'{100.0 * valid / max(1, tried):.1f} | {valid / max(1e-9, seconds) * 3600:.0f} |')
    return lines + ['']


def config_table(summaries: dict, configs: dict) -> list:
    """Return Markdown lines: per hand, grasp mode and synthesis config, its settings and kept / tried.

    ``configs``: the index's {tag: config dict}; kept and tried come from the pairs' ``PairCount.configs``.
    """
    rows = defaultdict(lambda: [0, 0])
    for hand, summary in summaries.items():
        for count in summary['pair_counts'].values():
            for (mode, tag), (kept, tried) in count.configs.items():
                rows[hand, mode, tag][0] += kept
                rows[hand, mode, tag][1] += tried
    lines = ['Per synthesis config (`configs/<tag>.json`; all objects): annealing steps, the hand points of '
             'the penetration term (`hand_point_subset`), the starts (`init_straddle_depth_m`: only starts '
             'whose open fingers straddle the object at that depth; see the dataset README) and the grasps '
             'kept.', '',
             '| hand | grasp mode | config | steps | hand points | starts | kept / tried |',
             '|---|---|---|---|---|---|---|']

    settings = defaultdict(lambda: ('?', '?', '?'))   # tag -> (steps, hand point subset, starts)
    for tag, data in configs.items():
        config = SynthesisConfig.from_dict(data)
        depth = config.init_straddle_depth_m
        starts = f'straddle {100 * depth:g} cm' if depth > 0 else 'all'
        settings[tag] = (config.anneal.n_steps, config.hand_point_subset, starts)

    def order(key):
        return hand_spec(key[0]).class_id, key[1], str(settings[key[2]]), str(key[2])

    for hand, mode, tag in sorted(rows, key=order):
        kept, tried = rows[hand, mode, tag]
        steps, subset, starts = settings[tag]
        lines.append(f'| {hand_spec(hand).display_name} | {mode} | {tag} | {steps} | {subset} | {starts} | '
                     f'{kept} / {tried} ({100 * kept / max(1, tried):.1f} %) |')
    return lines + ['']


def backend_table(shards: list) -> list:
    """Return Markdown lines comparing eager and ``torch_compile`` shards of one config on the same pairs.

    Per hand, grasp mode and synthesis config: valid / tried and valid per CPU-hour of each backend, over
    the objects that have shards of both under that config (other seeds of the same pairs).
    """
    totals = defaultdict(lambda: np.zeros(3))     # (hand, mode, tag, object, compiled): valid, tried, seconds
    for shard in shards:
        if shard.get('validated'):
            key = (shard['hand'], shard.get('grasp_mode', 'flexion'), shard.get('config_tag'),
                   shard['object'], bool(shard.get('torch_compile')))
            totals[key] += (shard['n_valid'], shard['n_tried'], shard['seconds'])
    per_config = defaultdict(lambda: np.zeros((2, 3)))
    for (hand, mode, tag, name, compiled), values in totals.items():
        if compiled and (hand, mode, tag, name, False) in totals:
            per_config[hand, mode, tag] += np.stack([totals[hand, mode, tag, name, False], values])
    if not per_config:
        return []
    lines = ['Optimizer backend (`synthesize_grasps --compile`): eager and compiled shards of the same '
             'synthesis config on the same pairs (other seeds). CPU-hours are the shards\' optimizer time as '
             'they ran, under whatever else loaded the machine then; `benchmark_synthesis` measures the '
             'speed of the two alone.', '',
             '| hand | grasp mode | config | eager valid / tried | eager valid / CPU-h | '
             'compiled valid / tried | compiled valid / CPU-h |', '|---|---|---|---|---|---|---|']
    for hand, mode, tag in sorted(per_config,
                                  key=lambda key: (hand_spec(key[0]).class_id, key[1], str(key[2]))):
        cells = []
        for valid, tried, seconds in per_config[hand, mode, tag]:
            cells += [f'{valid:.0f} / {tried:.0f} ({100 * valid / max(1, tried):.1f} %)',
                      f'{3600 * valid / max(1e-9, seconds):.0f}']
        lines.append(f'| {hand_spec(hand).display_name} | {mode} | {tag} | ' + ' | '.join(cells) + ' |')
    return lines + ['']


def main(argv=None) -> int:
    """Write the report of a dataset root."""
    parser = argparse.ArgumentParser(prog='dataset_report', description=__doc__.split('\n')[0])
    parser.add_argument('--root', type=Path, default=DEFAULT_ROOT)
    parser.add_argument('--out', type=Path, default=Path('src/dexgrasp_dataset/reports'))
    parser.add_argument('--no-gallery', dest='gallery', action='store_false',
                        help='skip the PNG galleries (about 20 s)')
    args = parser.parse_args(argv)
    summaries = hand_summaries(args.root)
    if not summaries:
        print(f'dataset_report: no validated shards under {args.root}', file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    _plots(summaries, args.out)
    gallery = _galleries(args.root, args.out) if args.gallery else []
    text = markdown(summaries, args.root)
    if gallery:
        text += '\n\n## Gallery (lowest-energy kept grasp per object)\n\n' + '\n'.join(gallery)
    (args.out / 'report.md').write_text(text + '\n')
    print(f'wrote {args.out}/report.md')
    return 0


if __name__ == '__main__':
    sys.exit(main())
