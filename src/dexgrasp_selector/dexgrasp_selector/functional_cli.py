"""``evaluate_functional``: the functional benchmark command (tqdm progress, resumable, report + renders).

Usage::

    evaluate_functional --out src/dexgrasp_selector/reports/functional            # full and single views
    evaluate_functional --out OUT --hands allegro --views full --objects mug knife --no-real   # quick
    evaluate_functional --out OUT --objects ycb+ --against OTHER_OUT    # the held-out YCB scans, paired

Results go to ``OUT/results.jsonl`` one (object, hand, view, task) per line as they come; a rerun skips the
(object, hand, view) already there, so a killed run resumes. ``OUT/report.md`` has the tables and
``OUT/renders/*.png`` the chosen grasps of both rules on part-coloured objects.
"""
import argparse
import json
from pathlib import Path
import sys
import time

import numpy as np
from tqdm import tqdm

from dexgrasp_affordance.segmenter import DEFAULT_ROTATIONS
from dexgrasp_hands.hand_specs import HAND_NAMES
from dexgrasp_sampler.guidance import add_guidance_arguments, guidance_from_arguments, UNGUIDED
from .functional import (Ablation, ABLATION_CHOICES, benchmark_objects, case_key, FunctionalBenchmark,
                         JUDGE_CONTACT_M, load_results, paired_comparison,
                         modes_in, per_task, random_rotation, same_judge, summarize, task_dependence, VIEWS)
from .selection import HOLD_PART_MAX_SHARE, HOLD_SAMPLING_SHARE, RECHECK_LOOK_PAST


def parse_args(argv=None):
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path('out/functional'), help='results, report, renders')
    parser.add_argument('--hands', nargs='+', default=list(HAND_NAMES), choices=HAND_NAMES)
    parser.add_argument('--views', nargs='+', default=list(VIEWS), choices=VIEWS)
    parser.add_argument('--physics', choices=('mesh', 'cloud'), default='mesh',
                        help='validate on the true mesh (default) or on the collision model of the cloud')
    parser.add_argument('--best-first-candidates', type=int, default=256,
                        help='sampled per (object, hand, view); each rule ranks them before physics and '
                             'takes the first valid one')
    parser.add_argument('--validate-all', type=int, default=0, metavar='N',
                        help='also validate the first N candidates and select among the valid ones '
                             '(task_all, paper_all), and measure achievable (N physics tests per case)')
    parser.add_argument('--procedural-per-family', type=int, default=1)
    parser.add_argument('--no-real', action='store_true',
                        help='leave out the held-out real meshes (ContactDB, YCB)')
    parser.add_argument('--against', type=Path, default=None, metavar='DIR',
                        help="another run's folder: the report compares the task rule with it, case by case")
    parser.add_argument('--objects', nargs='*', default=None,
                        help='only these object names (substring match)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--workers', type=int, default=2, help='physics worker processes')
    parser.add_argument('--affordance-checkpoint', default=None, help='default: the shipped one')
    parser.add_argument('--sampler-checkpoint', default=None, help='default: the shipped one')
    parser.add_argument('--affordance-rotations', type=int, default=DEFAULT_ROTATIONS, metavar='K',
                        help='segment each cloud as the mean over K fixed rotations of it, as '
                             f'affordance_node does (default {DEFAULT_ROTATIONS}; 1: the bare network)')
    parser.add_argument('--renders', type=int, default=6, help='cases drawn into OUT/renders')
    parser.add_argument('--hold-sampling', type=float, default=HOLD_SAMPLING_SHARE, metavar='SHARE',
                        help="this share of the best-first candidates is sampled on a task's small hold "
                             "part (a handle, a stem) alone, in place of whole-cloud ones (the planner's "
                             "default; 0: none, as before)")
    parser.add_argument('--hold-part-max-share', type=float, default=HOLD_PART_MAX_SHARE, metavar='SHARE',
                        help='hold sampling only on a hold part at most this share of the cloud (1: also a '
                             "mug's body for 'pour')")
    parser.add_argument('--hold-sampler', default=None, metavar='CHECKPOINT',
                        help="hold sampling with this hold-mask checkpoint: the part's grasps are sampled "
                             'on the whole cloud with the part as the hold region (default: on the part '
                             'alone)')
    parser.add_argument('--hold-weight', type=float, default=1.0,
                        help='with --hold-sampler: classifier-free guidance weight towards the part '
                             '(1: none)')
    parser.add_argument('--no-recheck-refined', dest='recheck_refined', action='store_false',
                        help="task rule: take the first valid candidate, as before the planner checked the "
                             'refined grasp (default: the first valid one whose refined hand still holds '
                             'mostly the hold parts and keeps the free parts free, as the planner does)')
    parser.add_argument('--recheck-look-past', type=int, default=RECHECK_LOOK_PAST, metavar='N',
                        help='with the check: validate at most N candidates past the batch of the first '
                             f'valid one, looking for one that keeps the task (default {RECHECK_LOOK_PAST})')
    add_guidance_arguments(parser, UNGUIDED)
    ablation = parser.add_argument_group('ablations', 'give the selector the truth instead of an estimate')
    ablation.add_argument('--normals', choices=ABLATION_CHOICES['normals'], default='estimated')
    ablation.add_argument('--segmentation', choices=ABLATION_CHOICES['segmentation'], default='model')
    ablation.add_argument('--free-check', choices=ABLATION_CHOICES['free_check'], default='aligned')
    ablation.add_argument('--min-hold-fraction', type=float, default=Ablation.min_hold_fraction,
                          help="the task rule's share of contact on hold parts (0: one point is enough)")
    ablation.add_argument('--preferred-hold-fraction', type=float, default=Ablation.preferred_hold_fraction,
                          help="the task rule ranks first the feasible grasps with this share of contact on "
                               "hold parts (0: no preference)")
    ablation.add_argument('--free-margin-m', type=float, default=Ablation.free_margin_m,
                          help="the task rule's margin around free parts, m")
    ablation.add_argument('--free-threshold', type=float, default=Ablation.free_threshold,
                          help="the task rule's maybe-free grade: free score at least this (0.99: the "
                               "surely free parts only, the rule before)")
    ablation.add_argument('--unseen', choices=ABLATION_CHOICES['unseen'], default=Ablation.unseen,
                          help="single views: keep the mirrored guess of the unseen side's free parts free "
                               "(the selector's default) or judge by what is seen only")
    ablation.add_argument('--facing-cos', type=float, default=Ablation.facing_cos,
                          help="the selector counts a contact where the hand's and the object's normals have "
                               "a dot product at most this (1: off, aligned distance alone; the judge keeps "
                               "its own)")
    args = parser.parse_args(argv)
    try:
        args.ablation = Ablation(
            normals=args.normals, segmentation=args.segmentation, free_check=args.free_check,
            min_hold_fraction=args.min_hold_fraction, preferred_hold_fraction=args.preferred_hold_fraction,
            free_margin_m=args.free_margin_m, unseen=args.unseen, free_threshold=args.free_threshold,
            facing_cos=args.facing_cos)
        args.guidance_config = guidance_from_arguments(args, UNGUIDED)
    except ValueError as error:   # GuidanceConfigError is one
        parser.error(str(error))
    return args


def main(argv=None) -> int:
    """Run (or resume) the benchmark and write the report."""
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    results_path = args.out / 'results.jsonl'
    rows = load_results(results_path)
    done = {case_key(r['object'], r['hand'], r['view']) for r in rows}
    done |= {line.strip() for line in (args.out / 'done.txt').read_text().splitlines()} \
        if (args.out / 'done.txt').is_file() else set()
    objects = benchmark_objects(args.procedural_per_family, not args.no_real, args.seed)
    if args.objects:
        objects = [o for o in objects if any(name in o.name for name in args.objects)]
    jobs = [(k, o, hand, view) for k, o in enumerate(objects) for hand in args.hands for view in args.views
            if case_key(o.name, hand, view) not in done]
    print(f'{len(objects)} objects, {len(jobs)} (object, hand, view) to run, {len(done)} done before',
          flush=True)
    bench = FunctionalBenchmark(args.physics, args.validate_all, args.seed, args.workers,
                                args.affordance_checkpoint, args.best_first_candidates,
                                ablation=args.ablation, guidance=args.guidance_config,
                                hold_sampling=args.hold_sampling,
                                hold_part_max_share=args.hold_part_max_share, hold_sampler=args.hold_sampler,
                                hold_weight=args.hold_weight, affordance_rotations=args.affordance_rotations,
                                recheck_refined=args.recheck_refined,
                                recheck_look_past=args.recheck_look_past,
                                sampler_checkpoint=args.sampler_checkpoint)
    started = time.time()
    renders = []
    try:
        for k, obj, hand, view in tqdm(jobs, desc='functional', file=sys.stdout, mininterval=10):
            case_seed = hash_seed(args.seed, obj.name, hand, view)
            posed = obj.rotated(random_rotation(hash_seed(args.seed, obj.name)))
            cases = bench.run_case(posed, hand, view, case_seed)
            with open(results_path, 'a') as handle:
                for case in cases:
                    handle.write(json.dumps(case.row()) + '\n')
            with open(args.out / 'done.txt', 'a') as handle:
                handle.write(case_key(obj.name, hand, view) + '\n')
            rows += [case.row() for case in cases]
            renders += [(posed, case) for case in cases
                        if case.success.get('task') != case.success.get('paper')]
    finally:
        bench.close()
    print(f'ran {len(jobs)} in {(time.time() - started) / 60:.1f} min', flush=True)
    write_report(args, rows, bench.tasks, renders[:args.renders])
    return 0


def hash_seed(*parts) -> int:
    """Return a stable seed from names (Python's hash() changes per process)."""
    import zlib
    return zlib.crc32('|'.join(str(p) for p in parts).encode()) & 0x7FFFFFFF


MODE_TITLES = {'task': 'task rule', 'paper': 'paper rule', 'task_all': 'task rule, all validated',
               'paper_all': 'paper rule, all validated'}


def subset_flag(name: str, chosen, everything) -> str:
    """Return ``--name a b`` when only some of ``everything`` ran, else nothing."""
    return '' if list(chosen) == list(everything) else f' --{name} {" ".join(chosen)}'


def ablation_flags(ablation: Ablation) -> str:
    """Return the command-line flags of the ablations that differ from the pipeline's own."""
    names = tuple(ABLATION_CHOICES) + ('min_hold_fraction', 'preferred_hold_fraction', 'free_margin_m',
                                       'free_threshold', 'facing_cos')
    return ''.join(f' --{name.replace("_", "-")} {getattr(ablation, name)}' for name in names
                   if getattr(ablation, name) != getattr(Ablation(), name))


def hold_sampling_flag(share: float, max_share: float = HOLD_PART_MAX_SHARE) -> str:
    """Return the hold-sampling flags that differ from the planner's defaults."""
    flags = '' if share == HOLD_SAMPLING_SHARE else f' --hold-sampling {share}'
    return flags + ('' if max_share == HOLD_PART_MAX_SHARE else f' --hold-part-max-share {max_share}')


def guidance_flags(args) -> str:
    """Return the collision-guidance flags of a guided run (none for the plain sampler)."""
    if args.guidance == 'none':
        return ''
    return (f' --guidance {args.guidance} --guidance-steps {args.guidance_steps} --guidance-scale '
            f'{args.guidance_scale} --refine-steps {args.refine_steps} --guidance-margin-mm '
            f'{args.guidance_margin_mm} --guidance-moves {args.guidance_moves}')


def optional_flag(name: str, value) -> str:
    """Return `` --name value`` when the option was given."""
    return f' --{name} {value}' if value else ''


def objects_flag(objects) -> str:
    """Return the --objects flag when the run was restricted to some objects."""
    return f' --objects {" ".join(objects)}' if objects else ''


# A chosen grasp that touches a free part with at most this share of its contacts is a near miss: a
# fingertip on the rim, not a hand over the spout (the judge fails both; the split says which it was).
NEAR_MISS_SHARE = 0.05


def failure_reason(detail: dict, chosen: bool) -> str:
    """Return why one case failed, from the judge's figures of the chosen grasp."""
    if not chosen:
        return 'no valid candidate'
    if detail['free_contacts']:
        near = detail['free_contacts'] <= NEAR_MISS_SHARE * detail['contacts']
        return f'touches a free part ({"at most" if near else "over"} {NEAR_MISS_SHARE:.0%} of its contacts)'
    return 'mostly off the hold parts' if detail['contacts'] else 'no contact'


def write_report(args, rows: list, tasks: dict, renders: list) -> None:
    """Write report.md with the tables, and renders of chosen grasps (task vs paper rule)."""
    table = summarize(rows)
    modes = modes_in(rows)
    command = (f'evaluate_functional --out {args.out} --physics {args.physics} --best-first-candidates '
               f'{args.best_first_candidates} --validate-all {args.validate_all} --procedural-per-family '
               f'{args.procedural_per_family}{" --no-real" if args.no_real else ""} --seed {args.seed}'
               f'{subset_flag("hands", args.hands, HAND_NAMES)}{subset_flag("views", args.views, VIEWS)}'
               f'{ablation_flags(args.ablation)}{objects_flag(args.objects)}'
               f'{optional_flag("affordance-checkpoint", args.affordance_checkpoint)}'
               f'{optional_flag("sampler-checkpoint", args.sampler_checkpoint)}'
               f' --affordance-rotations {args.affordance_rotations}'
               f'{optional_flag("against", args.against)}{guidance_flags(args)}'
               f'{hold_sampling_flag(args.hold_sampling, args.hold_part_max_share)}'
               f'{optional_flag("hold-sampler", args.hold_sampler)}'
               f'{optional_flag("hold-weight", args.hold_weight if args.hold_weight != 1.0 else None)}'
               f'{"" if args.recheck_refined else " --no-recheck-refined"}'
               f'{optional_flag("recheck-look-past", args.recheck_look_past)}')
    lines = ['# Functional benchmark', '', f'`{command}`', '',
             'Objects never trained on (held-out procedural objects, held-out rule-labelled ContactDB '
             'meshes and YCB scans), randomly rotated; the pipeline sees a full cloud or one camera view; '
             'physics '
             + ('on the true mesh.' if args.physics == 'mesh' else
                'on the collision model of the cloud, the chosen grasp re-judged on the true mesh.'), '',
             'Functional success: physically valid, touching, at least half of its contact points '
             f'(ground-truth points within {JUDGE_CONTACT_M * 1000:.0f} mm aligned distance of the hand, '
             'where the hand faces them) on hold parts, none on a free part. Both rules run best-first over '
             f'the same {args.best_first_candidates} sampled candidates. Percent of (object, task) cases. '
             '*Old judge*: the task rule\'s choices judged by aligned distance alone, as before the facing '
             'test (a finger pressed into a thin wall touched the inside).', '',
             '| view | hand | cases | ' + ' | '.join(MODE_TITLES[m] for m in modes)
             + ' | task rule, old judge | achievable | validated (task rule) |',
             '|---|---|---:|' + '---:|' * (len(modes) + 3)]
    for (view, hand), entry in table.items():
        bold = '**' if hand == 'mean' else ''
        cells = ' | '.join(f'{bold}{entry[m]:.1f}{bold}' for m in modes)
        lines.append(f'| {view} | {bold}{hand}{bold} | {entry["cases"]:.0f} | {cells} | '
                     f'{entry["task_old_judge"]:.1f} | {entry["achievable"]:.1f} | '
                     f'{entry["validated"]:.1f} |')
    lines += ['', '## Does the task change the grasp?', '',
              'Pairs of tasks with different hold/free parts on the same candidates whose chosen grasps '
              'differ.', '', '| view | rule | differ | pairs |', '|---|---|---:|---:|']
    for (view, mode), (share, pairs) in task_dependence(rows, tasks).items():
        lines.append(f'| {view} | {MODE_TITLES[mode]} | {share:.1f} % | {pairs} |')
    lines += ['', '## Per task (all hands and objects)', '',
              '| task | view | cases | ' + ' | '.join(MODE_TITLES[m] for m in modes) + ' |',
              '|---|---|---:|' + '---:|' * len(modes)]
    for (task, view), entry in sorted(per_task(rows).items()):
        cells = ' | '.join(f'{entry[m]:.1f}' for m in modes)
        lines.append(f'| {task} | {view} | {entry["cases"]} | {cells} |')
    if args.against is not None:
        lines += paired_lines(rows, load_results(args.against / 'results.jsonl'), args.against)
    failures = {}
    for r in rows:
        if not r['success']['task']:
            reason = failure_reason(r['detail']['task'], r['chosen']['task'] >= 0)
            believed = r.get('feasible', {}).get('task')
            counts = failures.setdefault(reason, [0, 0, 0])
            counts[0 if believed is None else 1 if believed else 2] += 1
    lines += ['', '## Why the task rule failed', '',
              'Split by what the selector believed of its choice, on the cloud with the parts it was given '
              '(the network\'s, or the truth under --segmentation oracle): *feasible* (it holds the hold '
              'parts and keeps the free parts free: the parts or the cloud misled it) or *compromise* (no '
              'valid candidate it ranked was feasible: the candidates fell short).', '',
              '| reason | cases | believed feasible | compromise |', '|---|---:|---:|---:|']
    lines += [f'| {reason} | {sum(n)} | {n[1]} | {n[2]} |'
              for reason, n in sorted(failures.items(), key=lambda item: -sum(item[1]))]
    if renders:
        (args.out / 'renders').mkdir(exist_ok=True)
        lines += ['', '## Chosen grasps where the rules disagree (green: hold parts, red: free parts)', '']
        for i, (obj, case) in enumerate(renders):
            name = f'renders/case_{i}.png'
            render_case(obj, case, tasks[case.task], args.out / name)
            lines.append(f'![{case.object} {case.hand} {case.view} {case.task}]({name})')
    (args.out / 'report.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines[:10 + len(table)]), flush=True)


def paired_lines(rows: list, before: list, folder: Path) -> list:
    """Report lines comparing the task rule's successes with another run's on the same cases."""
    judged = '' if same_judge(rows, before) else \
        '; that run predates the facing test, so both sides are judged by the old judge'
    lines = ['', f'## Against `{folder}` (task rule, the same cases{judged})', '',
             '| view | cases | this run | that run | succeed only here | only there | sign test p '
             '| (object, hand) better / worse | their sign test p |',
             '|---|---:|---:|---:|---:|---:|---:|---:|---:|']
    for view, entry in paired_comparison(rows, before).items():
        lines.append(f'| {view} | {entry["cases"]} | {entry["now"]:.1f} | {entry["before"]:.1f} | '
                     f'{entry["gained"]} | {entry["lost"]} | {entry["p"]:.3f} | '
                     f'{entry["clusters_better"]} / {entry["clusters_worse"]} of {entry["clusters"]} | '
                     f'{entry["cluster_p"]:.3f} |')
    lines += ['', 'The tasks of one (object, hand, view) share its candidates: for a change of the '
              'candidates (another sampler) the (object, hand) sign test is the honest one; the case test '
              'treats correlated cases as independent.']
    return lines


def render_case(obj, case, task, path: Path) -> None:
    """Two panels (task rule, paper rule): the object's parts and the chosen hand."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from dexgrasp_affordance.labels import SEEN_LABELS
    hold = np.isin(obj.labels, [SEEN_LABELS.index(label) for label in task.hold])
    free = np.isin(obj.labels, [SEEN_LABELS.index(label) for label in task.free])
    colours = np.where(free[:, None], [[0.85, 0.15, 0.15]], np.where(hold[:, None], [[0.2, 0.7, 0.2]],
                                                                     [[0.75, 0.75, 0.75]]))
    figure = plt.figure(figsize=(10, 5))
    for panel, mode in enumerate(('task', 'paper')):  # the two rules on the same candidates
        axis = figure.add_subplot(1, 2, panel + 1, projection='3d')
        axis.scatter(*obj.points.T, s=1, c=colours)
        if mode in case.hands:
            axis.scatter(*case.hands[mode].T, s=2, c='tab:blue')
        verdict = 'success' if case.success[mode] else 'fail'
        axis.set_title(f'{mode} rule: {verdict}', fontsize=9)
        centre, radius = obj.points.mean(axis=0), np.ptp(obj.points, axis=0).max() * 0.7
        for setter, c in zip((axis.set_xlim, axis.set_ylim, axis.set_zlim), centre):
            setter(c - radius, c + radius)
        axis.set_axis_off()
    figure.suptitle(f'{case.object}, {case.hand}, {case.view} cloud, "{case.task}"', fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)


if __name__ == '__main__':
    sys.exit(main())
