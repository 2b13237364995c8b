#!/usr/bin/env python3
"""Would closing the fingers onto the object before judging hold a starved pair's grasps? A diagnostic.

The starved pairs' candidates fail because only one or two contacts carry force once the position-controlled
joints close (``contact_model_trial.py --forces``). The discriminator's contact-aware refinement only moves
hand points within 5 mm of the object, so a finger a centimetre off never presses. This trial synthesizes
shards for HAND on OBJECT as ``contact_model_trial.py`` does, then judges every candidate as synthesized and
after a pre-squeeze: ``--squeeze-steps`` steps of the same refinement with the points up to D of the object
taking part, for each D of ``--distances-m``. The shipped discriminator (its own 5 mm refinement included)
judges every variant; "kept" is valid and at most the dataset's penetration limit deep. Nothing is written.

    source scripts/env.sh && python3 scripts/squeeze_trial.py ezgripper ycb+hammer --seeds 9000 9001
"""
import argparse
from dataclasses import replace

import numpy as np

from contact_model_trial import candidates
from dexgrasp_dataset.dataset import MAX_TRAINING_PENETRATION_M
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.objects import load_object
from dexgrasp_physics.params import PhysicsParams
from dexgrasp_physics.refinement import refine_grasps
from dexgrasp_physics.validator import _initial_config, PhysicsValidator


def _arguments():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('hand')
    parser.add_argument('object', help="MultiDex object name, e.g. 'ycb+cracker_box'")
    parser.add_argument('--seeds', type=int, nargs='+', default=[9000])
    parser.add_argument('--hand-point-subset', choices=('even', 'leading'), default='leading')
    parser.add_argument('--distances-m', type=float, nargs='+', default=[0.01, 0.02])
    parser.add_argument('--squeeze-steps', type=int, default=3)
    return parser.parse_args()


def squeezed(grasps: GraspSet, validator: PhysicsValidator, target, distance_m: float,
             steps: int) -> GraspSet:
    """Return the grasps after ``steps`` refinement steps with points up to ``distance_m`` taking part."""
    hand_model = validator.hand_model(grasps.hand)
    settings = replace(PhysicsParams().refinement, contact_distance_m=distance_m)
    config = _initial_config(hand_model, grasps)
    for _ in range(steps):
        config = refine_grasps(hand_model, config, target.geometry, settings).config
    # the base rotation is not refined: keep the caller's matrix exactly, as the validator does
    return GraspSet(grasps.hand, grasps.rotation, config[:, :3], config[:, 6:], grasps.object_name)


def kept(judged: GraspSet) -> np.ndarray:
    """Return which grasps are valid and no deeper than the dataset's training limit."""
    return (np.asarray(judged.extras['valid'], dtype=bool)
            & (np.asarray(judged.extras['penetration_m']) <= MAX_TRAINING_PENETRATION_M))


def main() -> int:
    """Judge each shard's candidates as synthesized and pre-squeezed; print kept counts per variant."""
    args = _arguments()
    validator = PhysicsValidator(workers=1)
    target = validator.prepare_object(mesh=load_object(args.object).mesh)
    variants = ['as synthesized'] + [f'pre-squeeze {1000 * d:g} mm x{args.squeeze_steps}'
                                     for d in args.distances_m]
    totals, any_kept, tried = np.zeros(len(variants), int), 0, 0
    for seed in args.seeds:
        grasps = candidates(args.hand, args.object, seed, args.hand_point_subset, 0.0)
        grasps.object_name = args.object
        sets = [grasps] + [squeezed(grasps, validator, target, d, args.squeeze_steps)
                           for d in args.distances_m]
        verdicts = np.stack([kept(validator.validate(s, target)[0]) for s in sets])     # (variants, B)
        totals += verdicts.sum(1)
        any_kept += int(verdicts.any(0).sum())
        tried += len(grasps)
        print(f'  seed {seed}: kept ' + ', '.join(f'{v} {n}' for v, n in zip(variants, verdicts.sum(1))) +
              f'; candidates kept by any variant {verdicts.any(0).sum()}/{len(grasps)}', flush=True)
    print(f'{args.hand} on {args.object}, {tried} candidates: ' +
          ', '.join(f'{v} {n}' for v, n in zip(variants, totals)) + f'; any variant {any_kept}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
