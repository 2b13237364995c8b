"""evaluate_sampler: the paper's metrics for a grasp sampler on the 10 MultiDex test objects.

For every (hand, test object) it samples N grasps (the sampler rotates the object randomly, as the paper
does), judges them with the Physics Discriminator (paper protocol, refinement on) and reports per hand and
as the mean over hands. The sampler sees 2048 surface samples, or with ``--clouds single-view`` one depth
camera's view (issue 26); the judge always has the true mesh.

* success rate: share of raw samples that pass the physics test, %;
* diversity: standard deviation of the joint angles over the successful grasps (mean over joints), rad;
* collision depth: maximum penetration of hand into object per successful grasp, averaged, mm;
* clean success (issue 30): share of raw samples that pass the physics test **and** penetrate at most
  ``CLEAN_PENETRATION_M`` (5 mm), %;

with bootstrap 95 % intervals (grasps resampled within each object), fixed seeds. Writes JSON, a Markdown
table laid out like the paper's Table 1, and bar plots (PNG). The paper leaves Robotiq-3F out of its mean;
when a row has it, the table also shows the mean over the paper's four hands, the figure the paper's
44.73 % compares to.
"""
from dataclasses import asdict, dataclass, field
import json
from pathlib import Path

import numpy as np

from dexgrasp_hands.hand_specs import HAND_NAMES, hand_spec
from dexgrasp_hands.objects import multidex_split, named_objects

PAPER_FULLSET = {'success_pct': 44.73, 'diversity_rad': 0.214, 'collision_mm': 15.41}
# The hands the paper's means are over (its Robotiq-3F model collided with itself in Isaac Gym).
PAPER_HANDS = ('ezgripper', 'barrett', 'allegro', 'shadowhand')
CLEAN_PENETRATION_M = 0.005     # a clean success: valid and no deeper into the object than this
CLOUD_KINDS = ('full', 'single-view')   # what the sampler sees: surface samples, or one depth camera's view


@dataclass
class ObjectResult:
    """Raw per-(hand, object) outcome: which samples passed, their joint angles and penetration."""

    hand: str
    object_name: str
    valid: np.ndarray            # (N,) bool
    theta: np.ndarray            # (N, dof)
    penetration_m: np.ndarray    # (N,)


@dataclass
class Metric:
    """A value with its bootstrap 95 % interval."""

    value: float
    low: float
    high: float


@dataclass
class HandMetrics:
    """The metrics of one hand (or of the mean over hands); clean success is None in older reports."""

    success_pct: Metric
    diversity_rad: Metric
    collision_mm: Metric
    clean_success_pct: Metric | None = None
    samples: int = 0
    successes: int = 0
    clean_successes: int = 0


@dataclass
class EvaluationReport:
    """Everything the table and the plots show, plus how it was made."""

    model: str
    per_hand: dict
    mean: HandMetrics
    settings: dict = field(default_factory=dict)
    # {hand: {object: [valid, clean, samples]}}: issue 30 asks that no (hand, object) pair be at 0
    per_pair: dict = field(default_factory=dict)


def clean_successes(valid: np.ndarray, penetration_m: np.ndarray,
                    limit_m: float = CLEAN_PENETRATION_M) -> np.ndarray:
    """(N,) bool: the grasps that are valid and penetrate the object by at most ``limit_m``."""
    valid = np.asarray(valid, dtype=bool)
    penetration_m = np.asarray(penetration_m, dtype=float)
    if valid.shape != penetration_m.shape:
        raise ValueError(f'valid has shape {valid.shape} and penetration_m {penetration_m.shape}; '
                         'expected one of each per grasp')
    return valid & (penetration_m <= limit_m)


def _metrics(results: list) -> tuple:
    valid = np.concatenate([r.valid for r in results])
    clean = np.concatenate([clean_successes(r.valid, r.penetration_m) for r in results])
    thetas = np.concatenate([r.theta[r.valid] for r in results]) if valid.any() else np.zeros((0, 1))
    depth = np.concatenate([r.penetration_m[r.valid] for r in results]) if valid.any() else np.zeros(0)
    success = 100.0 * valid.mean() if len(valid) else float('nan')
    diversity = float(thetas.std(axis=0).mean()) if len(thetas) > 1 else float('nan')
    collision = 1000.0 * float(depth.mean()) if len(depth) else float('nan')
    clean_success = 100.0 * clean.mean() if len(clean) else float('nan')
    return success, diversity, collision, clean_success


def _resample(results: list, rng: np.random.Generator) -> list:
    resampled = []
    for r in results:
        index = rng.integers(0, len(r.valid), len(r.valid))
        resampled.append(ObjectResult(r.hand, r.object_name, r.valid[index], r.theta[index],
                                      r.penetration_m[index]))
    return resampled


def hand_metrics(results: list, bootstrap: int = 1000, seed: int = 0) -> HandMetrics:
    """Metrics of one hand's results with bootstrap 95 % intervals."""
    point = _metrics(results)
    rng = np.random.default_rng(seed)
    draws = np.array([_metrics(_resample(results, rng)) for _ in range(bootstrap)])
    metrics = []
    for k in range(4):
        column = draws[:, k][np.isfinite(draws[:, k])]
        low, high = (np.percentile(column, [2.5, 97.5]) if len(column) else (np.nan, np.nan))
        metrics.append(Metric(float(point[k]), float(low), float(high)))
    valid = np.concatenate([r.valid for r in results])
    clean = np.concatenate([clean_successes(r.valid, r.penetration_m) for r in results])
    return HandMetrics(*metrics, samples=int(len(valid)), successes=int(valid.sum()),
                       clean_successes=int(clean.sum()))


def mean_metrics(per_hand: dict) -> HandMetrics:
    """Mean over hands of each metric (and of its interval ends, a conservative summary).

    Clean success is averaged when every hand has it (reports made before it existed have None).
    """
    fields = ('success_pct', 'diversity_rad', 'collision_mm', 'clean_success_pct')
    averaged = []
    for name in fields:
        values = [getattr(m, name) for m in per_hand.values()]
        if any(v is None for v in values):
            averaged.append(None)
            continue
        averaged.append(Metric(*(float(np.nanmean([getattr(v, part) for v in values]))
                                 for part in ('value', 'low', 'high'))))
    return HandMetrics(*averaged, samples=sum(m.samples for m in per_hand.values()),
                       successes=sum(m.successes for m in per_hand.values()),
                       clean_successes=sum(m.clean_successes for m in per_hand.values()))


def paper_hands_mean(evaluation: 'EvaluationReport') -> HandMetrics | None:
    """Mean over the paper's four hands, when the row has them and more (else the plain mean is that)."""
    if not set(PAPER_HANDS) < set(evaluation.per_hand):
        return None
    return mean_metrics({hand: evaluation.per_hand[hand] for hand in PAPER_HANDS})


def evaluate(sample, judge, hands=HAND_NAMES, objects=None, n_per_object: int = 64, seed: int = 0,
             progress=None) -> list:
    """Sample and judge ``n_per_object`` grasps per (hand, test object); return the ObjectResults.

    ``sample(hand, object_name, n, seed) -> GraspSet`` in the object frame; ``judge(grasps, object_name)
    -> GraspSet`` with extras ``valid`` and ``penetration_m``.
    """
    results = []
    for hand, object_name, pair_seed in pair_seeds(hands, objects or multidex_split()['test'], seed):
        results.append(evaluate_pair(sample, judge, hand, object_name, n_per_object, pair_seed))
        if progress:
            progress(hand, object_name, results[-1])
    return results


def pair_seeds(hands, objects, seed: int) -> list:
    """(hand, object, seed) per pair, hand-major: each pair's seed is fixed, wherever and whenever it runs."""
    return [(hand, object_name, seed + 1000 * h + o) for h, hand in enumerate(hands)
            for o, object_name in enumerate(objects)]


def evaluate_pair(sample, judge, hand: str, object_name: str, n_per_object: int, seed: int) -> ObjectResult:
    """Sample and judge one (hand, object) pair (``evaluate``)."""
    grasps = sample(hand_spec(hand).name, object_name, n_per_object, seed)
    judged = judge(grasps, object_name)
    return ObjectResult(hand, object_name, np.asarray(judged.extras['valid'], dtype=bool),
                        np.asarray(judged.theta), np.asarray(judged.extras['penetration_m']))


@dataclass(frozen=True)
class SamplerSetup:
    """What builds the sampling function (``_sample_function``); Dask workers get it and build their own."""

    checkpoints: tuple | None        # absolute paths, or None for the shipped checkpoint
    kind: str
    steps: int
    points_per_object: int
    guidance: object = None
    clouds: str = 'full'


def evaluate_on_dask(setup: SamplerSetup, hands, objects=None, n_per_object: int = 64, seed: int = 0,
                     progress=None, address: str | None = None, workers: int = 2) -> tuple:
    """``evaluate`` with the pairs as Dask jobs (``dexgrasp_dataset.cluster``); return (results, timings).

    The results come in ``evaluate``'s order whatever order the pairs finish in, and are those of a serial
    run with one torch thread (the workers sample with one); the timings are each pair's sampling seconds.
    ``progress`` is called as pairs finish.
    """
    from dexgrasp_dataset.cluster import run_on_dask
    pairs = pair_seeds(hands, objects or multidex_split()['test'], seed)
    jobs = [(index, setup, hand, object_name, n_per_object, pair_seed)
            for index, (hand, object_name, pair_seed) in enumerate(pairs)]
    finished = {}

    def keep(outcome):
        index, result, sampling_s = outcome
        finished[index] = result, sampling_s
        if progress:
            progress(result.hand, result.object_name, result)
    run_on_dask(jobs, _evaluate_pair_on_dask_worker, keep, None, address, workers,
                describe=lambda job: f'{job[2]}/{job[3]} (seed {job[5]})')
    return [finished[i][0] for i in range(len(jobs))], [finished[i][1] for i in range(len(jobs))]


_WORKER_EVALUATION = None   # (SamplerSetup, sample, judge, timings) of this Dask worker process


def _evaluate_pair_on_dask_worker(job) -> tuple:
    """Sample and judge one pair in a Dask worker; return (its index, ObjectResult, sampling seconds)."""
    index, setup, hand, object_name, n_per_object, seed = job
    sample, judge, timings = _worker_evaluation(setup)
    result = evaluate_pair(sample, judge, hand, object_name, n_per_object, seed)
    return index, result, timings.pop()


def _worker_evaluation(setup: SamplerSetup) -> tuple:
    """Return this worker's (sample, judge, timings), built once per process and setup (loading is slow)."""
    global _WORKER_EVALUATION
    if _WORKER_EVALUATION is None or _WORKER_EVALUATION[0] != setup:
        import torch
        from dexgrasp_dataset.cluster import in_process_validator
        # One thread, whatever the worker's environment: torch's thread count moves the sampled joint
        # angles by up to 2e-5 rad, so only one-thread runs give the same numbers everywhere.
        torch.set_num_threads(1)
        timings = []
        sample = _sample_function(_samplers_by_hand(setup.checkpoints), setup.kind, setup.steps,
                                  setup.points_per_object, setup.guidance, timings, setup.clouds)
        # The worker is a daemonic process: the validator simulates in it, not in processes of its own.
        _WORKER_EVALUATION = (setup, sample, in_process_validator(), timings)
    return _WORKER_EVALUATION[1:]


def report(model: str, results: list, settings: dict, bootstrap: int = 1000) -> EvaluationReport:
    """Aggregate ObjectResults into per-hand and mean metrics."""
    per_hand = {}
    for hand in dict.fromkeys(r.hand for r in results):
        per_hand[hand] = hand_metrics([r for r in results if r.hand == hand], bootstrap)
    per_pair = {}
    for r in results:
        clean = int(clean_successes(r.valid, r.penetration_m).sum())
        per_pair.setdefault(r.hand, {})[r.object_name] = [int(r.valid.sum()), clean, len(r.valid)]
    return EvaluationReport(model, per_hand, mean_metrics(per_hand), settings, per_pair)


def pairs_table(evaluation: EvaluationReport) -> str:
    """Markdown: success % per (object, hand), clean success in brackets; pairs at 0 in bold."""
    hands = list(evaluation.per_pair)
    objects = list(dict.fromkeys(o for pairs in evaluation.per_pair.values() for o in pairs))
    rows = ['| object | ' + ' | '.join(hand_spec(h).display_name for h in hands) + ' |',
            '|---' * (1 + len(hands)) + '|']
    for name in objects:
        cells = []
        for hand in hands:
            valid, clean, samples = evaluation.per_pair[hand].get(name, (0, 0, 0))
            cell = f'{100 * valid / max(samples, 1):.0f} ({100 * clean / max(samples, 1):.0f})'
            cells.append(f'**{cell}**' if samples and valid == 0 else cell)
        rows.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    counts = [count for pairs in evaluation.per_pair.values() for count in pairs.values()]
    zero = sum(1 for valid, _, samples in counts if samples and not valid)
    rows.append(f'\n{zero} of {len(counts)} (hand, object) pairs at 0 % success. Cells: success % '
                '(clean success %).')
    return '\n'.join(rows)


def _cells(metrics: HandMetrics) -> list:
    success, clean = metrics.success_pct, metrics.clean_success_pct
    return [f'{success.value:.2f} [{success.low:.1f}, {success.high:.1f}]',
            f'{clean.value:.2f} [{clean.low:.1f}, {clean.high:.1f}]' if clean is not None else '–',
            f'{metrics.diversity_rad.value:.3f}', f'{metrics.collision_mm.value:.2f}']


def markdown_table(reports: list) -> str:
    """Rows like the paper's Table 1: per hand Succ. / Clean / Div. / Col., the mean, the paper's 4-hand mean.

    Clean is the clean success (valid and at most 5 mm deep); '–' in rows from reports made before it.
    """
    hands = list(dict.fromkeys(h for r in reports for h in r.per_hand))
    four_hand = all(paper_hands_mean(r) is not None for r in reports)
    groups = [f'{hand_spec(h).display_name} Succ. %' for h in hands] + ['Mean Succ. %']
    groups += ['Mean of the paper\'s 4 hands Succ. %'] if four_hand else []
    header = '| model | ' + ' | '.join(f'{group} | Clean % | Div. rad | Col. mm' for group in groups) + ' |'
    rows = [header, '|---' * (1 + 4 * len(groups)) + '|']
    for r in reports:
        cells = [cell for h in hands for cell in _cells(r.per_hand[h])] + _cells(r.mean)
        cells += _cells(paper_hands_mean(r)) if four_hand else []
        rows.append(f'| {r.model} | ' + ' | '.join(cells) + ' |')
    paper = [str(PAPER_FULLSET['success_pct']), '–', str(PAPER_FULLSET['diversity_rad']),
             str(PAPER_FULLSET['collision_mm'])]
    blanks = ['–'] * 4 * (len(hands) + (1 if four_hand else 0))
    rows.append('| paper fullset (Isaac Gym, MultiDex, no Robotiq-3F) | ' + ' | '.join(blanks + paper) + ' |')
    return '\n'.join(rows)


def bar_plot(reports: list, path: Path) -> None:
    """Bar charts (success, clean success, diversity, collision) per hand and model, with the intervals."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    hands = list(dict.fromkeys(h for r in reports for h in r.per_hand)) + ['mean']
    figure, axes = plt.subplots(1, 4, figsize=(20, 4))
    width = 0.8 / max(1, len(reports))
    for axis, (name, label) in zip(axes, (('success_pct', 'success rate (%)'),
                                          ('clean_success_pct', 'clean success: valid, <= 5 mm (%)'),
                                          ('diversity_rad', 'diversity (rad)'),
                                          ('collision_mm', 'collision depth (mm)'))):
        for i, r in enumerate(reports):
            metrics = [r.per_hand.get(h, r.mean) if h != 'mean' else r.mean for h in hands]
            if any(getattr(m, name) is None for m in metrics):
                continue
            values = np.array([getattr(m, name).value for m in metrics])
            errors = np.array([[getattr(m, name).value - getattr(m, name).low,
                                getattr(m, name).high - getattr(m, name).value] for m in metrics]).T
            axis.bar(np.arange(len(hands)) + i * width, values, width, yerr=np.abs(errors), label=r.model,
                     capsize=2)
        axis.set_xticks(np.arange(len(hands)) + width * (len(reports) - 1) / 2)
        axis.set_xticklabels([hand_spec(h).display_name if h != 'mean' else 'mean' for h in hands],
                             rotation=30, fontsize=8)
        axis.set_title(label)
    axes[0].legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def save(reports: list, out_dir: Path) -> None:
    """Write results.json, table.md and metrics.png."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'results.json').write_text(json.dumps([asdict(r) for r in reports], indent=2))
    (out_dir / 'table.md').write_text(markdown_table(reports) + '\n')
    with_pairs = [r for r in reports if r.per_pair]
    if with_pairs:
        (out_dir / 'pairs.md').write_text('\n\n'.join(f'**{r.model}**\n\n{pairs_table(r)}'
                                                      for r in with_pairs) + '\n')
    bar_plot(reports, out_dir / 'metrics.png')


def _samplers_by_hand(checkpoints: list) -> dict:
    """Map every hand to the sampler that serves it: one checkpoint for all, or one per hand (baseline)."""
    from .sampler import GraspSampler
    by_hand = {}
    for checkpoint in checkpoints or [None]:
        sampler = GraspSampler(checkpoint)
        for hand in sampler.hands or HAND_NAMES:
            if hand in by_hand:
                raise ValueError(f'{hand} is served by {by_hand[hand].checkpoint} and {sampler.checkpoint}')
            by_hand[hand] = sampler
    return by_hand


def evaluation_cloud(object_name: str, clouds: str, points_per_object: int) -> np.ndarray:
    """Return the cloud the sampler sees (object frame): surface samples or one camera view.

    The grasps are judged on the true mesh either way, so a single view's figure is what a robot with one
    depth camera gets (issue 26).
    """
    from dexgrasp_hands.objects import load_object, sample_object_cloud
    mesh = load_object(object_name).mesh
    if clouds == 'full':
        return sample_object_cloud(mesh, points_per_object, 0).points
    if clouds == 'single-view':
        from .dataset import single_view_azimuth_deg, single_view_points
        return single_view_points(mesh, single_view_azimuth_deg(object_name))
    raise ValueError(f'clouds {clouds!r}; expected one of {CLOUD_KINDS}')


def _sample_function(by_hand: dict, kind: str, steps: int, points_per_object: int, guidance=None,
                     timings: list | None = None, cloud_kind: str = 'full'):
    from .guidance import UNGUIDED
    clouds = {}

    def sample(hand, object_name, n, seed):
        if object_name not in clouds:
            clouds[object_name] = evaluation_cloud(object_name, cloud_kind, points_per_object)
        result = by_hand[hand].sample(clouds[object_name], hand, n, kind, steps, seed, object_name,
                                      guidance=guidance or UNGUIDED)
        if timings is not None:
            timings.append(result.elapsed_s)
        return result.grasps
    return sample


def main(argv=None) -> int:
    """Evaluate one checkpoint (or one per hand, for the baseline) and write JSON, Markdown and PNG."""
    import argparse
    import sys
    import time
    from tqdm import tqdm
    from dexgrasp_physics import validate_grasp_set
    parser = argparse.ArgumentParser(prog='evaluate_sampler', description=__doc__.split('\n')[0])
    parser.add_argument('--checkpoint', nargs='+', default=None,
                        help='default: the shipped checkpoint; several: one per hand (the baseline)')
    parser.add_argument('--name', default=None, help='row name in the table (default: checkpoint file)')
    parser.add_argument('--hands', nargs='+', default=list(HAND_NAMES))
    parser.add_argument('--objects', nargs='+', default=None,
                        help="object names or sets ('test', 'wide-holdout': issue 30's held-out household "
                             "shapes, dexgrasp_hands.objects.WIDE_HELD_OUT); default: the 10 MultiDex test "
                             'objects')
    parser.add_argument('--n', type=int, default=64, help='grasps per (hand, object)')
    parser.add_argument('--sampler', default='ddim', choices=('ddim', 'ddpm'))
    parser.add_argument('--steps', type=int, default=10, help='DDIM steps')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--clouds', default='full', choices=CLOUD_KINDS,
                        help="what the sampler sees: 2048 surface samples ('full') or one noisy depth view "
                             "(dataset.single_view_points: 320 x 240, 0.5 m, 30 degrees up, from an azimuth "
                             "fixed by the object's name); judged on the true mesh either way")
    parser.add_argument('--bootstrap', type=int, default=1000)
    parser.add_argument('--out', type=Path, default=Path('out/evaluation'))
    from dexgrasp_dataset.cluster import add_scheduler_argument, scheduler_address, SchedulerUnreachable
    add_scheduler_argument(parser, 'serial', 'one pair after another in this process')
    parser.add_argument('--workers', type=int, default=2, help='Dask worker processes for --scheduler dask')
    from .guidance import add_guidance_arguments, guidance_from_arguments, GuidanceConfigError, UNGUIDED
    add_guidance_arguments(parser, UNGUIDED)    # unguided unless asked: the paper's rows keep their meaning
    args = parser.parse_args(argv)
    try:
        guidance = guidance_from_arguments(args)
    except GuidanceConfigError as error:
        parser.error(str(error))
    if guidance.guides_steps and args.sampler != 'ddim':
        parser.error(f'--guidance {guidance.mode} guides DDIM steps; use --sampler ddim')
    by_hand = _samplers_by_hand(args.checkpoint)
    timings = []
    sample = _sample_function(by_hand, args.sampler, args.steps, 2048, guidance, timings, args.clouds)
    hands = [hand_spec(h).name for h in args.hands if hand_spec(h).name in by_hand]
    objects = named_objects(args.objects or ['test'])
    bar = tqdm(total=len(hands) * len(objects), unit='pair')

    def progress(hand, object_name, result):
        bar.set_postfix_str(f'{hand}/{object_name}: {int(result.valid.sum())}/{len(result.valid)} valid')
        bar.update(1)
    started = time.perf_counter()
    if args.scheduler == 'serial':
        results = evaluate(sample, validate_grasp_set, hands, objects, args.n, args.seed, progress)
    else:
        checkpoints = tuple(str(Path(c).resolve()) for c in args.checkpoint) if args.checkpoint else None
        setup = SamplerSetup(checkpoints, args.sampler, args.steps, 2048, guidance, args.clouds)
        try:
            results, timings = evaluate_on_dask(setup, hands, objects, args.n, args.seed, progress,
                                                scheduler_address(args.scheduler), args.workers)
        except SchedulerUnreachable as error:
            print(error, file=sys.stderr)
            return 2
    bar.close()
    used = {hand: by_hand[hand] for hand in hands}
    # ancestral DDPM runs every one of the checkpoint's T steps; --steps only sets DDIM's
    steps = args.steps
    if args.sampler == 'ddpm':
        lengths = sorted({s.config.diffusion.n_steps for s in used.values()})
        steps = lengths[0] if len(lengths) == 1 else lengths
    settings = {'checkpoint': sorted({str(s.checkpoint) for s in used.values()}),
                'sampler': args.sampler, 'steps': steps,
                'n_per_object': args.n, 'objects': objects, 'seed': args.seed, 'clouds': args.clouds,
                'protocol': 'paper (0.5 m/s^2, 2 cm, refinement on), MuJoCo',
                'wall_s': round(time.perf_counter() - started, 1),
                'guidance': guidance.as_dict(), 'sampling_s': round(sum(timings), 2),
                'clean_penetration_mm': 1000 * CLEAN_PENETRATION_M,
                'data': {hand: s.data_info for hand, s in used.items()}}
    name = args.name or '+'.join(sorted({s.checkpoint.stem for s in used.values()}))
    evaluation = report(name, results, settings, args.bootstrap)
    save([evaluation], args.out)
    print(markdown_table([evaluation]))
    print(f'wrote {args.out}/results.json, table.md, metrics.png')
    return 0


if __name__ == '__main__':
    import sys
    sys.exit(main())
