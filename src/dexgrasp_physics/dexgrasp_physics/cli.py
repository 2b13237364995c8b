"""validate_grasps: judge a GraspSet file against a named object; print a table and a summary.

Usage::

    validate_grasps grasps.npz --object contactdb+mug [--protocol strict] [--no-refinement]
                    [--workers 2] [--out judged.npz] [--png grasp.png --png-index 0]
"""
import argparse
import sys

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.objects import load_object, UnknownObject

from .collision import DecompositionError
from .params import ParameterError, PhysicsParams, PROTOCOL_ACCELERATION, TEST_DIRECTIONS
from .plots import grasp_figure
from .validator import GraspInputError, PhysicsValidator


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('grasps', help='GraspSet .npz file')
    parser.add_argument('--object', help='object name, e.g. contactdb+mug (default: the file\'s object_name)')
    parser.add_argument('--protocol', default='paper', choices=sorted(PROTOCOL_ACCELERATION))
    parser.add_argument('--threshold-m', type=float, default=0.02)
    parser.add_argument('--no-refinement', action='store_true', help='test the grasps exactly as given')
    parser.add_argument('--workers', type=int, default=0, help='worker processes (0: one per core)')
    parser.add_argument('--cache-dir', default=None, help='convex decomposition cache (~/.cache/dexgrasp)')
    parser.add_argument('--out', help='write the judged (refined) GraspSet here')
    parser.add_argument('--png', help='write a PNG of one grasp: before/after refinement and displacements')
    parser.add_argument('--png-index', type=int, default=0)
    return parser.parse_args(argv)


def format_table(result: GraspSet) -> str:
    """One line per grasp: verdict, displacement per direction (mm), penetration (mm), reason."""
    extras = result.extras
    directions = ' '.join(f'{d:>7}' for d in TEST_DIRECTIONS)
    header = f'{"#":>4} {"valid":>5} {directions} {"pen_mm":>7}  reason'
    lines = [header, '     ' + ' ' * 6 + '(displacement, mm)']
    for i in range(len(result)):
        shown = ' '.join(f'{v * 1000:7.1f}' for v in extras['displacement_m'][i])
        lines.append(f'{i:4d} {"yes" if extras["valid"][i] else "no":>5} {shown} '
                     f'{extras["penetration_m"][i] * 1000:7.2f}  {extras["failure_reason"][i]}')
    return '\n'.join(lines)


def format_summary(result: GraspSet, elapsed_s: float, protocol_tag: str) -> str:
    """Summarise: valid share, penetration of the valid grasps, speed."""
    valid = result.extras['valid']
    penetration = result.extras['penetration_m'][valid] * 1000
    depth = f'{penetration.mean():.2f} mm mean, {penetration.max():.2f} mm max' if valid.any() else 'n/a'
    return (f'{int(valid.sum())} of {len(result)} grasps valid ({valid.mean() * 100:.1f} %), protocol '
            f'{protocol_tag}; penetration of valid grasps {depth}; {elapsed_s:.2f} s, '
            f'{len(result) / elapsed_s:.1f} grasps/s')


def main(argv=None) -> int:
    """Entry point of ``validate_grasps``."""
    args = _arguments(argv)
    try:
        grasps = GraspSet.load(args.grasps)
        name = args.object or grasps.object_name
        if not name:
            raise UnknownObject('the grasp file names no object; pass --object')
        params = PhysicsParams(protocol=args.protocol, threshold_m=args.threshold_m).with_changes(
            refinement__enabled=not args.no_refinement)
        validator = PhysicsValidator(params, workers=args.workers or None, cache_dir=args.cache_dir)
        target = validator.prepare_object(mesh=load_object(name).mesh)
        result, details = validator.validate(grasps, target, record_trajectories=bool(args.png))
    except (OSError, ValueError, UnknownObject, GraspInputError, DecompositionError, ParameterError) as error:
        print(f'validate_grasps: {error}', file=sys.stderr)
        return 2
    try:
        print(format_table(result))
        print(format_summary(result, details.elapsed_s, params.protocol_tag))
        if args.out:
            result.object_name = name
            print(f'wrote {result.save(args.out)}')
        if args.png:
            i = int(np.clip(args.png_index, 0, len(result) - 1))
            grasp_figure(args.png, validator.hand_model(grasps.hand), target.mesh, details.initial_config[i],
                         details.refined_config[i], details.trajectories[i], title=f'{grasps.hand} #{i}',
                         threshold_m=params.threshold_m)
            print(f'wrote {args.png}')
    finally:
        validator.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
