"""The pieces that stop abandoned work, without DDS.

The validator's stop check, the wait for the workers, and the physics node's bounded list of cancelled calls.
"""
from concurrent.futures import Future

import numpy as np
import pytest

from dexgrasp_hands.grasp_set import GraspSet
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
