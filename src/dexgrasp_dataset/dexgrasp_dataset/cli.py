r"""``synthesize_grasps``: make or extend the grasp dataset, per hand and object, resumable, in parallel.

Example (2 hands x 2 training objects, 32 candidates each, 2 worker processes)::

    synthesize_grasps --hands allegro ezgripper --objects contactdb+apple ycb+baseball \\
        --batch-size 32 --steps 300 --workers 2 --out src/dexgrasp_dataset/data --gallery

Shards already on disk are skipped; every shard is written atomically and index.json is rebuilt at the
start, at most once a minute and at the end, so an interrupted run continues where it stopped. ``--seeds``
adds further shards per pair.
``--mode scissor`` synthesizes scissor grasps (Robotiq-3F: small objects pinched between fingers B and C)
into their own shards; without ``--hands`` it takes the hands that have the mode.

To fill the dataset towards a target, ``--fill-to 100`` leaves out the pairs that already hold 100 grasps
training keeps, and ``--min-yield 0.02`` the pairs where fewer than 2 % of this mode's candidates became
kept grasps over at least ``STARVED_AFTER_TRIED`` tries (more seeds will not fill those). With several
seeds, a pair's later seeds are left out once its finished shards reach the target (the shards in
flight then still finish). ``--new-seeds 1`` gives each pair its own next unused seed instead of one
seed for all, so pairs whose seeds ran ahead and pairs that lag both move on::

    synthesize_grasps --objects train --new-seeds 1 --fill-to 100 --min-yield 0.02 --workers 2

``--scheduler dask`` runs the shards on a local Dask cluster of ``--workers`` processes, and
``--scheduler tcp://host:8786`` on a running Dask cluster (``cluster.py``); the workers return the shards
and this process writes them, so the same shard files come out wherever they ran.
"""
import argparse
from dataclasses import replace
from functools import partial
import multiprocessing
import os
from pathlib import Path
import queue
import sys
import time

from dexgrasp_hands.hand_specs import GRASP_MODES, HAND_NAMES, hand_spec
from dexgrasp_hands.objects import named_objects

from .cluster import add_scheduler_argument, in_process_validator, LOCAL_PROCESSES, run_on_dask, \
    scheduler_address, SchedulerUnreachable
from .config import HAND_POINT_SUBSETS, SynthesisConfig
from .dataset import check_current, DEFAULT_ROOT, pair_counts, PairCount, rebuild_index, shard_done, \
    shard_kept_alone, shard_stem, STARVED_AFTER_TRIED, unused_seeds, write_shard
from .optimizer import cpp_compiler


def _hands(names: list | None, mode: str) -> list:
    """Return the hands to run: the named ones (each must have ``mode``), else all that have it."""
    if names is None:
        return [name for name in HAND_NAMES if mode in hand_spec(name).grasp_modes]
    hands = [hand_spec(name).name for name in names]
    lacking = [hand for hand in hands if mode not in hand_spec(hand).grasp_modes]
    if lacking:
        having = [name for name in HAND_NAMES if mode in hand_spec(name).grasp_modes]
        raise ValueError(f'grasp mode {mode!r}: {", ".join(lacking)} lack it; hands with it: {having}')
    return hands


INDEX_REFRESH_S = 60.0      # how often a run rebuilds index.json while shards come in (_IndexRefresh)


def _synthesize(job, validator):
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    from .synthesis import synthesize_shard
    hand, object_name, seed, config, _, _, compiled = job
    return synthesize_shard(hand, object_name, seed, config, validator, compiled)


def _store_shard(out, gallery: bool, grasps, metadata: dict) -> dict:
    """Write the shard (and its gallery PNG); return its metadata."""
    write_shard(out, grasps, metadata)
    if gallery:
        from .gallery import render_gallery
        stem = shard_stem(metadata['hand'], metadata['object'], metadata['seed'], metadata['grasp_mode'])
        render_gallery(grasps, Path(out) / 'gallery' / f'{stem}.png')
    return metadata


def _run_job(job, in_pool: bool = False):
    grasps, metadata = _synthesize(job, in_process_validator() if in_pool else None)
    return _store_shard(job[4], job[5], grasps, metadata)


def _synthesize_on_dask_worker(job):
    """Return the shard (GraspSet, metadata) unwritten: the client writes it, wherever the worker runs."""
    return _synthesize(job, in_process_validator())


def _job_name(job) -> str:
    hand, object_name, seed, config = job[:4]
    return shard_stem(hand, object_name, seed, config.grasp_mode)


def build_parser() -> argparse.ArgumentParser:
    """Return the command's argument parser."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--hands', nargs='+', help='hand names (default: all five, or those with --mode)')
    parser.add_argument('--mode', choices=GRASP_MODES, default='flexion',
                        help='grasp mode: which joints close the grasp (default flexion; HandSpec)')
    parser.add_argument('--objects', nargs='+', default=['train'],
                        help="object names, or 'train', 'test', 'all' (MultiDex split), 'wide-train' (issue "
                             "30's wider training set, dexgrasp_hands.objects.wide_split), 'generated' (the "
                             "generated household objects); default train")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument('--seeds', nargs='+', type=int, default=[0], help='one shard per seed and pair')
    seeds.add_argument('--new-seeds', type=int, metavar='K',
                       help="one shard for each of a pair's K smallest seeds with no shard of this mode yet")
    parser.add_argument('--batch-size', type=int, default=SynthesisConfig.batch_size)
    parser.add_argument('--steps', type=int, default=SynthesisConfig().anneal.n_steps)
    parser.add_argument('--annealing-period', type=int, default=SynthesisConfig().anneal.annealing_period,
                        help='steps between temperature decays (AnnealSettings; for A/B runs)')
    parser.add_argument('--hand-point-subset', choices=HAND_POINT_SUBSETS,
                        default=SynthesisConfig().hand_point_subset,
                        help="hand points tested against the object (SynthesisConfig; 'leading' reproduces "
                             "shards made before the setting existed)")
    parser.add_argument('--palm-clearance-m', type=float, default=SynthesisConfig().palm_clearance_m,
                        help='keep the palm this far outside the object (SynthesisConfig; default 0: off)')
    parser.add_argument('--init-straddle-depth-m', type=float,
                        default=SynthesisConfig().init_straddle_depth_m,
                        help='start only where the open fingers straddle the object at this depth past the '
                             'hull (SynthesisConfig; default 0: off)')
    parser.add_argument('--workers', type=int, default=1, help='worker processes (one torch thread each)')
    add_scheduler_argument(parser, LOCAL_PROCESSES, '--workers processes of this machine')
    parser.add_argument('--out', type=Path, default=DEFAULT_ROOT, help=f'dataset root ({DEFAULT_ROOT})')
    parser.add_argument('--gallery', action='store_true', help='write a PNG per shard under <out>/gallery')
    parser.add_argument('--compile', action='store_true',
                        help='run the energy through torch.compile (needs a C++ compiler): faster steps '
                             'after a one-off build per worker and hand; shards record torch_compile')
    parser.add_argument('--fill-to', type=int, metavar='N',
                        help='leave out pairs that already hold N grasps training keeps')
    parser.add_argument('--min-yield', type=float, metavar='F',
                        help=f'leave out pairs whose kept/tried in this mode is below F after '
                             f'{STARVED_AFTER_TRIED} or more tries')
    return parser


def main(argv=None) -> int:
    """Run the synthesis for every (hand, object, seed) shard not yet on disk."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.fill_to is not None and args.fill_to < 1:
        parser.error(f'--fill-to {args.fill_to}: give a target of at least 1 kept grasp per pair')
    if args.new_seeds is not None and args.new_seeds < 1:
        parser.error(f'--new-seeds {args.new_seeds}: give at least 1 seed per pair')
    if args.min_yield is not None and not 0.0 < args.min_yield <= 1.0:
        parser.error(f'--min-yield {args.min_yield}: give a fraction of the candidates, in (0, 1]')
    if args.compile and cpp_compiler() is None:
        parser.error('--compile: torch.compile needs a C++ compiler (g++ or clang++, or CXX); none found')
    from tqdm import tqdm
    try:
        hands = _hands(args.hands, args.mode)
        check_current(args.out)
    except ValueError as error:
        print(error, file=sys.stderr)
        return 2
    if args.out.is_dir():
        rebuild_index(args.out)        # the fill and starved judgements read it; a killed run left it behind
    try:
        config = SynthesisConfig.for_mode(args.mode, batch_size=args.batch_size,
                                          hand_point_subset=args.hand_point_subset,
                                          palm_clearance_m=args.palm_clearance_m,
                                          init_straddle_depth_m=args.init_straddle_depth_m,
                                          ).with_steps(args.steps)
    except ValueError as error:
        parser.error(str(error))
    config = replace(config, anneal=replace(config.anneal, annealing_period=args.annealing_period))
    counts = pair_counts(args.out) if args.fill_to is not None or args.min_yield is not None else {}
    pairs = _pairs_to_fill(named_objects(args.objects), hands, args, config.tag(), counts)
    # Object-major order: an interrupted run leaves every hand covered on the objects it reached.
    jobs = [(hand, obj, seed, config, args.out, args.gallery, args.compile) for obj, hand in pairs
            for seed in _seeds_of(args, hand, obj)]
    print(f'{len(jobs)} shards to make under {args.out} (config {config.tag()})', file=sys.stderr)
    started = time.perf_counter()
    refresh = _IndexRefresh(args.out)
    tally = _FillTally(args.out, args.fill_to, counts)
    with tqdm(total=len(jobs), unit='shard') as bar:
        def finished(metadata):
            tally.add(metadata)
            _report(bar, metadata, refresh)

        def full(job):                 # a pair that reached --fill-to during this run: its later seeds go
            if tally.full(job[0], job[1]):
                bar.total -= 1
                return True
            return False

        try:
            _run_jobs_where_asked(jobs, args, finished, full)
        except SchedulerUnreachable as error:
            print(error, file=sys.stderr)
            return 2
    rebuild_index(args.out)
    if tally.left_out:
        print(f'left out {tally.left_out} shards of pairs that reached {args.fill_to} kept grasps during '
              f'the run', file=sys.stderr)
    print(f'done in {time.perf_counter() - started:.0f} s', file=sys.stderr)
    return 0


def _seeds_of(args, hand: str, object_name: str) -> list:
    """Return a pair's seeds to run: its next unused ones (``--new-seeds``), else ``--seeds`` not on disk."""
    if args.new_seeds is not None:
        return unused_seeds(args.out, hand, object_name, args.new_seeds, args.mode)
    return [seed for seed in args.seeds if not shard_done(args.out, hand, object_name, seed, args.mode)]


def _run_jobs_where_asked(jobs: list, args, finished, skip) -> None:
    """Run the jobs on this machine's processes, or on Dask, where the client writes each shard."""
    if args.scheduler == LOCAL_PROCESSES:
        _run_jobs(jobs, args.workers, finished, skip)
        return
    run_on_dask(jobs, _synthesize_on_dask_worker,
                lambda shard: finished(_store_shard(args.out, args.gallery, *shard)), skip,
                scheduler_address(args.scheduler), args.workers, describe=_job_name)


def _run_jobs(jobs: list, workers: int, finished, skip, run=_run_job) -> None:
    """Run ``run(job)`` for each job on ``workers`` processes, and ``finished(result)`` as each ends.

    A job is handed to a worker only when one is free, and ``skip(job)`` is asked then, so that it can
    judge by the jobs finished so far (``--fill-to`` with several seeds per pair).
    """
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            if not skip(job):
                finished(run(job))
        return
    results = queue.SimpleQueue()
    pending = iter(jobs)
    running = 0
    with multiprocessing.get_context('spawn').Pool(workers) as pool:
        while True:
            while running < workers:
                job = next((job for job in pending if not skip(job)), None)
                if job is None:
                    break
                pool.apply_async(partial(run, in_pool=True), (job,), callback=results.put,
                                 error_callback=results.put)
                running += 1
            if running == 0:
                return
            result = results.get()
            running -= 1
            if isinstance(result, BaseException):
                raise result
            finished(result)


class _FillTally:
    """Kept grasps per pair: as counted at the start of the run, plus the shards finished since."""

    def __init__(self, root, fill_to: int | None, counts: dict):
        self.root, self.fill_to, self.left_out = root, fill_to, 0
        self.kept = {pair: count.kept for pair, count in counts.items()}

    def add(self, metadata: dict) -> None:
        if self.fill_to is not None:
            pair = (metadata['hand'], metadata['object'])
            self.kept[pair] = self.kept.get(pair, 0) + shard_kept_alone(self.root, metadata)

    def full(self, hand: str, object_name: str) -> bool:
        if self.fill_to is None or self.kept.get((hand, object_name), 0) < self.fill_to:
            return False
        self.left_out += 1
        return True


def _pairs_to_fill(objects: list, hands: list, args, config_tag: str, counts: dict) -> list:
    """Return the (object, hand) pairs to run, leaving out (and naming) full ones and starved ones.

    Starved is judged on the shards of this config (``config_tag``): a pair given up at 500 annealing
    steps gets a fresh trial at 2000.
    """
    pairs = [(obj, hand) for obj in objects for hand in hands]
    if args.fill_to is None and args.min_yield is None:
        return pairs
    full, starved, chosen = [], [], []
    for obj, hand in pairs:
        count = counts.get((hand, obj), PairCount())
        if args.fill_to is not None and count.kept >= args.fill_to:
            full.append(f'{hand}/{obj} ({count.kept})')
        elif args.min_yield is not None and count.starved(args.mode, args.min_yield, config_tag):
            kept, tried = count.yield_of(args.mode, config_tag)
            starved.append(f'{hand}/{obj} ({kept}/{tried})')
        else:
            chosen.append((obj, hand))
    for what, names in ((f'holding {args.fill_to} kept grasps', full),
                        (f'below {args.min_yield} kept per {args.mode} candidate of this config', starved)):
        if names:
            print(f'left out {len(names)} pairs {what}: {", ".join(names)}', file=sys.stderr)
    return chosen


class _IndexRefresh:
    """Rebuild the index at most every ``INDEX_REFRESH_S`` while shards come in.

    A rebuild reads every shard's header (about 0.8 s at 4300 shards): once per shard it took a fifth of
    a core when Barrett shards finished every 4 s. The shards are the truth; the run rebuilds at its end
    and the next run at its start, so an interrupted run leaves no shard out of the index for long.
    """

    def __init__(self, root):
        self.root = root
        self.last = time.monotonic()

    def __call__(self) -> None:
        if time.monotonic() - self.last >= INDEX_REFRESH_S:
            rebuild_index(self.root)
            self.last = time.monotonic()


def _report(bar, metadata: dict, refresh: _IndexRefresh) -> None:
    refresh()
    valid = metadata['n_valid'] if metadata['validated'] else 'unvalidated'
    bar.set_postfix_str(f"{metadata['hand']}/{metadata['object']}: {metadata['n_candidate_ok']}/"
                        f"{metadata['n_tried']} ok, valid {valid}, {metadata['seconds']:.0f} s")
    bar.update()


if __name__ == '__main__':
    sys.exit(main())
