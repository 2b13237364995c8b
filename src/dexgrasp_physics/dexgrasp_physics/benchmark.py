"""benchmark_physics: grasps validated per second, per hand, with and without refinement.

    benchmark_physics [--object contactdb+mug] [--grasps 60] [--workers 0] [--hands allegro barrett]
                      [--save-grasps DIR]

The grasps are made by closing each hand around the object (``synthetic.closing_grasps``; not timed); the
timing covers what a caller waits for: refinement, the six-direction test in the workers, penetration.
Models are compiled and workers started by a warm-up call first, as in a running node.
"""
import argparse
from pathlib import Path
import time

from dexgrasp_hands.hand_specs import HAND_NAMES
from dexgrasp_hands.objects import load_object

from .params import PhysicsParams
from .synthetic import closing_grasps
from .validator import PhysicsValidator


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--object', default='contactdb+mug')
    parser.add_argument('--grasps', type=int, default=60)
    parser.add_argument('--workers', type=int, default=0, help='0: one per core')
    parser.add_argument('--hands', nargs='+', default=list(HAND_NAMES))
    parser.add_argument('--protocol', default='paper')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--substeps', type=int, default=None, help='physics steps per control step '
                        f'(default {PhysicsParams().solver.substeps})')
    parser.add_argument('--cache-dir', default=None)
    parser.add_argument('--save-grasps', help='folder for the generated GraspSets (for validate_grasps)')
    return parser.parse_args(argv)


def _rate(validator, grasps, target, params) -> tuple:
    validator.validate(grasps.subset(range(min(4, len(grasps)))), target, params=params)   # warm-up
    started = time.perf_counter()
    result, _ = validator.validate(grasps, target, params=params)
    elapsed = time.perf_counter() - started
    return len(grasps) / elapsed, int(result.extras['valid'].sum())


def main(argv=None) -> int:
    """Entry point of ``benchmark_physics``."""
    args = _arguments(argv)
    params = PhysicsParams(protocol=args.protocol)
    if args.substeps:
        params = params.with_changes(solver__substeps=args.substeps)
    validator = PhysicsValidator(params, workers=args.workers or None, cache_dir=args.cache_dir)
    try:
        target = validator.prepare_object(mesh=load_object(args.object).mesh)
        print(f'{args.object}: {len(target.pieces)} convex pieces; {validator.pool.workers} workers; '
              f'{args.grasps} grasps per hand; {params.protocol_tag}')
        print(f'{"hand":16} {"refined g/s":>12} {"valid":>6} {"unrefined g/s":>14} {"valid":>6}')
        for hand in args.hands:
            grasps = closing_grasps(validator.hand_model(hand), target.geometry, args.grasps, seed=args.seed,
                                    object_name=args.object)
            if args.save_grasps:
                grasps.save(Path(args.save_grasps) / f'{hand}_{args.object.replace("+", "_")}.npz')
            refined = _rate(validator, grasps, target, params)
            unrefined = _rate(validator, grasps, target, params.with_changes(refinement__enabled=False))
            print(f'{hand:16} {refined[0]:12.1f} {refined[1]:6d} {unrefined[0]:14.1f} {unrefined[1]:6d}',
                  flush=True)
    finally:
        validator.close()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
