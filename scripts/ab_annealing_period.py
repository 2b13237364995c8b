#!/usr/bin/env python3
"""A/B of the optimizer's annealing period for one hand: synthesize and judge shards into their own root.

    OMP_NUM_THREADS=1 python scripts/ab_annealing_period.py --hand shadowhand --period 3 --out out/ab/ap3
    OMP_NUM_THREADS=1 python scripts/ab_annealing_period.py --hand shadowhand --period 30 --out out/ab/ap30
    python scripts/ab_annealing_period.py --summarize out/ab/ap3 out/ab/ap30

Objects: every third training object of the MultiDex split, starved ones (``--skip``) left out, the first
``--objects``; each arm makes the same shards (same seeds, same starts), so the arms differ only in the
period. Run the arms in two shells to use both cores. Needs ``source scripts/env.sh``.
"""
import argparse
from dataclasses import replace
from functools import partial
import sys

STARVED = ('contactdb+cylinder_large', 'ycb+bleach_cleanser', 'ycb+cracker_box')


def run_arm(args) -> None:
    """Make and judge the arm's shards (resumable: finished shards are skipped)."""
    from dexgrasp_dataset.config import SynthesisConfig
    from dexgrasp_dataset.dataset import rebuild_index, shard_done, write_shard
    from dexgrasp_dataset.synthesis import synthesize_shard
    from dexgrasp_dataset.validation import find_validator
    from dexgrasp_hands.objects import multidex_split
    from dexgrasp_physics import PhysicsValidator
    objects = [name for name in multidex_split()['train'] if name not in args.skip][::3][:args.objects]
    config = SynthesisConfig.for_mode('flexion', batch_size=16).with_steps(500)
    config = replace(config, anneal=replace(config.anneal, annealing_period=args.period))
    validator = partial(find_validator(), validator=PhysicsValidator(workers=1))
    for name in objects:
        for seed in args.seeds:
            if shard_done(args.out, args.hand, name, seed):
                continue
            grasps, metadata = synthesize_shard(args.hand, name, seed, config, validator)
            write_shard(args.out, grasps, metadata)
            rebuild_index(args.out)
            print(name, seed, f"ok {metadata['n_candidate_ok']} valid {metadata['n_valid']}", flush=True)


def summarize(roots: list) -> None:
    """Print tried, pre-filter passes, valid, kept and kept per optimizer CPU-hour of each arm."""
    from dexgrasp_dataset.dataset import pair_counts, read_index
    for root in roots:
        shards = read_index(root)['shards']
        seconds = sum(shard['seconds'] for shard in shards)
        kept = sum(count.kept for count in pair_counts(root).values())
        print(f"{root}: tried {sum(s['n_tried'] for s in shards)}, pre-filter "
              f"{sum(s['n_candidate_ok'] for s in shards)}, valid {sum(s['n_valid'] for s in shards)}, "
              f"kept {kept}, optimizer {seconds:.0f} s, {kept / max(seconds, 1e-9) * 3600:.0f} kept / CPU-h")


def main(argv=None) -> int:
    """Run one arm, or summarize arms."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--hand', default='shadowhand')
    parser.add_argument('--period', type=int, default=30, help='AnnealSettings.annealing_period')
    parser.add_argument('--seeds', nargs='+', type=int, default=[200, 201])
    parser.add_argument('--objects', type=int, default=12)
    parser.add_argument('--skip', nargs='*', default=list(STARVED))
    parser.add_argument('--out', help='dataset root of this arm')
    parser.add_argument('--summarize', nargs='+', metavar='ROOT')
    args = parser.parse_args(argv)
    if args.summarize:
        summarize(args.summarize)
    elif args.out:
        run_arm(args)
    else:
        parser.error('give --out (run an arm) or --summarize ROOT...')
    return 0


if __name__ == '__main__':
    sys.exit(main())
