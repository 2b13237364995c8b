#!/usr/bin/env python3
"""Would another MuJoCo contact model hold a starved pair's grasps? A diagnostic, not part of the pipeline.

Synthesizes one shard of candidates for HAND on OBJECT (the 2000-step flexion config of
``scripts/fill_dataset.sh``, at a seed far from the dataset's), validates them with the shipped Physics
Discriminator (``condim`` 3: sliding friction only), then again with every geom's ``condim`` set to 4
(adds torsional friction) and 6 (adds rolling friction), and prints the verdicts and displacements. Nothing
is written to the dataset. The shipped discriminator is left as it is: every dataset figure is judged by it.
With ``--forces`` it also prints, per candidate, the normal force each hand body presses on the object
after settling (shipped discriminator), and how far the refinement moved the wrist; ``--no-refinement``
judges with the contact-aware refinement off; ``--palm-clearance-m 0.01`` synthesizes with the palm kept 1 cm
outside the object (``SynthesisConfig.palm_clearance_m``).

    source scripts/env.sh && python3 scripts/contact_model_trial.py ezgripper ycb+hammer --seed 9000
"""
import argparse
from dataclasses import replace
import time

import mujoco
import numpy as np
import torch

from dexgrasp_dataset.config import SynthesisConfig
from dexgrasp_dataset.optimizer import optimize_grasps
from dexgrasp_dataset.synthesis import cached_hand_model, cached_object_field, result_to_grasps, shard_seed
from dexgrasp_hands.objects import load_object
import dexgrasp_physics.scene as scene
import dexgrasp_physics.workers as workers
from dexgrasp_physics.params import PhysicsParams
from dexgrasp_physics.scene import GraspScene
from dexgrasp_physics.validator import PhysicsValidator, validate_grasp_set


def _arguments():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('hand')
    parser.add_argument('object', help="MultiDex object name, e.g. 'ycb+cracker_box'")
    parser.add_argument('--seed', type=int, default=9000)
    parser.add_argument('--hand-point-subset', choices=('even', 'leading'), default='leading')
    parser.add_argument('--palm-clearance-m', type=float, default=SynthesisConfig().palm_clearance_m,
                        help='synthesize with the palm-clearance term (SynthesisConfig; default 0: off)')
    parser.add_argument('--condims', type=int, nargs='+', default=[3, 4, 6])
    parser.add_argument('--forces', action='store_true',
                        help='print the settled contact forces per hand body')
    parser.add_argument('--no-refinement', action='store_true', help='judge without the refinement')
    return parser.parse_args()


def candidates(hand: str, object_name: str, seed: int, subset: str, palm_clearance_m: float):
    """Return one shard's optimized, unvalidated grasps."""
    torch.set_num_threads(1)
    config = SynthesisConfig.for_mode('flexion', batch_size=16, hand_point_subset=subset,
                                      palm_clearance_m=palm_clearance_m).with_steps(2000)
    hand_model = cached_hand_model(hand, 1024)
    field = cached_object_field(object_name, config.n_object_points, config.n_object_penetration_points,
                                config.object_sdf_grid)
    started = time.perf_counter()
    result = optimize_grasps(hand_model, field, config, seed=shard_seed(hand_model.name, object_name, seed),
                             compiled=True)
    print(f'{hand} on {object_name}, seed {seed}: {config.batch_size} candidates optimized in '
          f'{time.perf_counter() - started:.0f} s', flush=True)
    return result_to_grasps(hand_model, field, result, config)


SHIPPED_BUILD_GRASP_SPEC = scene.build_grasp_spec


def with_condim(condim: int):
    """Make every scene built from now on use ``condim`` for all its geoms (the hand's and the object's)."""
    def build(hand, pieces, params):
        spec = SHIPPED_BUILD_GRASP_SPEC(hand, pieces, params)
        for geom in spec.geoms:
            geom.condim = condim
        return spec
    scene.build_grasp_spec = build
    workers._SCENES.clear()          # scenes are cached per process: rebuild them with the new condim


def settled_forces(grasp_scene: GraspScene, config: np.ndarray, target: np.ndarray,
                   params: PhysicsParams) -> dict:
    """Return {hand body: summed normal force (N) on the object} after the discriminator's settling phase."""
    grasp_scene.reset(config, target)
    mujoco.mj_step(grasp_scene.model, grasp_scene.data, nstep=params.settle_steps * params.solver.substeps)
    forces, wrench = {}, np.zeros(6)
    for i in range(grasp_scene.data.ncon):
        bodies = grasp_scene.model.geom_bodyid[grasp_scene.data.contact.geom[i]]
        if grasp_scene.object_body in bodies:
            mujoco.mj_contactForce(grasp_scene.model, grasp_scene.data, i, wrench)
            hand_body = grasp_scene.model.body(int(bodies[bodies != grasp_scene.object_body][0])).name
            forces[hand_body] = round(forces.get(hand_body, 0.0) + float(wrench[0]), 1)
    return forces


def print_forces(grasps, object_name: str) -> None:
    """Print per candidate: directions held, the settled normal forces, the refinement's wrist step."""
    validator, params = PhysicsValidator(workers=1), PhysicsParams()
    target = validator.prepare_object(mesh=load_object(object_name).mesh)
    judged, details = validator.validate(grasps, target)
    hand_model = validator.hand_model(grasps.hand)
    scene = GraspScene.build(hand_model.name, tuple(hand_model.joint_names), target.pieces, params)
    held = (np.asarray(judged.extras['displacement_m']).reshape(len(grasps), -1) <= params.threshold_m).sum(1)
    for i in range(len(grasps)):
        wrist_mm = 1000 * np.linalg.norm(details.refined_config[i, :3] - details.initial_config[i, :3])
        forces = settled_forces(scene, details.initial_config[i], details.refined_config[i], params)
        print(f'  {i:2d}: held {held[i]} of 6, refinement moved the wrist {wrist_mm:.1f} mm, '
              f'normal force (N) {forces}', flush=True)


def main() -> int:
    """Validate one shard of candidates under each contact dimensionality."""
    args = _arguments()
    grasps = candidates(args.hand, args.object, args.seed, args.hand_point_subset, args.palm_clearance_m)
    if args.forces:
        print_forces(grasps, args.object)
    params = PhysicsParams()
    if args.no_refinement:
        params = replace(params, refinement=replace(params.refinement, enabled=False))
    for condim in args.condims:
        with_condim(condim)
        judged = validate_grasp_set(grasps, args.object, PhysicsValidator(params, workers=1))
        valid = np.asarray(judged.extras['valid'], dtype=bool)
        displacement = np.asarray(judged.extras['displacement_m']).reshape(len(grasps), -1)
        worst_cm = 100 * displacement.max(axis=1)
        held = (displacement <= params.threshold_m).sum(axis=1)
        print(f'  condim {condim}: valid {valid.sum()}/{len(grasps)}; directions held per grasp '
              f'{held.tolist()}; worst displacement (cm) {np.round(worst_cm, 1).tolist()}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
