"""crosscheck_physics: does the judge's verdict survive an independent rule.

    crosscheck_physics [--hand allegro] [--object contactdb+mug] [--grasps 100] [--grasps-file F.npz]

For the same grasps, the verdicts of the default test are compared with (a) the same test at half the
timestep (twice the substeps) and (b) the test with the acceleration doubled. (a) should agree almost
always -- a judge that flips with the timestep is not a judge; (b) may only turn passes into failures.
"""
import argparse

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.objects import load_object

from .params import PhysicsParams
from .synthetic import closing_grasps
from .validator import PhysicsValidator


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--hand', default='allegro')
    parser.add_argument('--object', default='contactdb+mug')
    parser.add_argument('--grasps', type=int, default=100)
    parser.add_argument('--grasps-file', help='judge these grasps instead of generated ones')
    parser.add_argument('--protocol', default='paper')
    parser.add_argument('--workers', type=int, default=0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--cache-dir', default=None)
    return parser.parse_args(argv)


def agreement_line(name: str, reference: np.ndarray, other: np.ndarray) -> str:
    """'rule: agreement x % (n/N); pass->fail a, fail->pass b'."""
    agree = reference == other
    return (f'{name:24} agreement {agree.mean() * 100:5.1f} % ({int(agree.sum())}/{len(agree)}); '
            f'pass->fail {int((reference & ~other).sum())}, fail->pass {int((~reference & other).sum())}; '
            f'valid {int(other.sum())}')


def main(argv=None) -> int:
    """Entry point of ``crosscheck_physics``."""
    args = _arguments(argv)
    params = PhysicsParams(protocol=args.protocol)
    validator = PhysicsValidator(params, workers=args.workers or None, cache_dir=args.cache_dir)
    try:
        target = validator.prepare_object(mesh=load_object(args.object).mesh)
        if args.grasps_file:
            grasps = GraspSet.load(args.grasps_file)
        else:
            grasps = closing_grasps(validator.hand_model(args.hand), target.geometry, args.grasps,
                                    seed=args.seed)
        rules = {
            'half timestep': params.with_changes(solver__substeps=2 * params.solver.substeps),
            'doubled acceleration': params.with_changes(acceleration_scale=2.0),
        }
        reference = validator.validate(grasps, target)[0].extras['valid']
        print(f'{grasps.hand} on {args.object}, {len(grasps)} grasps; reference {params.protocol_tag}: '
              f'{int(reference.sum())} valid')
        for name, rule in rules.items():
            other = validator.validate(grasps, target, params=rule)[0].extras['valid']
            print(agreement_line(name, reference, other), f'[{rule.protocol_tag}]')
    finally:
        validator.close()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
