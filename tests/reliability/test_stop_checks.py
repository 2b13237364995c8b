"""The pieces that stop abandoned work, without DDS.

The validator's stop check, the wait for the workers, and the physics node's bounded list of cancelled calls.
"""
from concurrent.futures import Future

import numpy as np
import pytest

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_physics import validator as validator_module
from dexgrasp_physics.validator import PhysicsValidator, ValidationStopped
from dexgrasp_physics.workers import PendingOutcomes


def test_a_stop_reason_ends_a_validation_before_any_work():
    grasps = GraspSet('ezgripper', np.eye(3)[None], [[0.0, 0.0, 0.2]], np.zeros((1, 2)))
    validator = PhysicsValidator(workers=1)
    with pytest.raises(ValidationStopped, match='caller gone'):
        validator.validate(grasps, target=None, stop=lambda: 'caller gone')     # no object needed: no work


def test_waiting_for_the_workers_gives_up_on_a_stop_and_drops_the_chunks_not_started():
    finished, waiting = Future(), Future()
    finished.set_result(['outcome'])
    asked = []

    def stop():
        asked.append(1)
        return 'cancelled' if len(asked) >= 3 else None
    assert PendingOutcomes([finished, waiting]).result(stop) is None
    assert waiting.cancelled() and len(asked) == 3
    assert PendingOutcomes([['a'], finished]).result(lambda: None) == ['a', 'outcome']


def test_the_physics_node_remembers_a_bounded_number_of_cancelled_calls():
    from dexgrasp_physics.physics_node import CancelledCalls
    cancelled = CancelledCalls()
    for k in range(CancelledCalls.MAX_CANCELLED + 10):
        cancelled.add(f'call-{k}')
    cancelled.add('')
    assert f'call-{CancelledCalls.MAX_CANCELLED + 9}' in cancelled
    assert 'call-0' not in cancelled and '' not in cancelled


def test_refinement_in_parts_gives_the_same_bits_as_one_batch():
    import trimesh
    from dexgrasp_physics.refinement import refine_grasps
    cylinder = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=24)
    validator = PhysicsValidator(workers=1)
    target = validator.prepare_object(mesh=cylinder)
    model = validator.hand_model('ezgripper')
    n = validator_module.STOP_CHECK_GRASPS + 44
    rng = np.random.default_rng(0)
    grasps = GraspSet('ezgripper', np.repeat(np.eye(3)[None], n, 0), rng.normal(scale=0.06, size=(n, 3)),
                      np.zeros((n, model.dof)))
    config = validator_module._initial_config(model, grasps)
    refine = lambda part: refine_grasps(model, part, target.geometry,  # noqa: E731
                                        validator.params.refinement).config
    asked = []
    in_parts = validator_module._in_parts(refine, config, lambda: asked.append(1))
    np.testing.assert_array_equal(in_parts, refine(config))
    assert len(asked) == 2
    with pytest.raises(ValidationStopped):
        validator_module._in_parts(refine, config, lambda: 'stop' if asked.append(1) or len(asked) > 3
                                   else None)
