"""The judge on grasps whose verdict is known: far away, closed around a cylinder, sunk deep, repeated."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_physics.params import PhysicsParams
from dexgrasp_physics.synthetic import closing_grasps

FREE_FLIGHT_M = 0.5 * 0.5 * 1.0 ** 2      # x = a t^2 / 2 for the paper's 0.5 m/s^2 over 1 s


@pytest.fixture(scope='module')
def closed_grasps(validator, cylinder_target):
    hand = validator.hand_model('ezgripper')
    return closing_grasps(hand, cylinder_target.geometry, 12, seed=0)


@pytest.fixture(scope='module')
def closed_result(validator, cylinder_target, closed_grasps):
    return validator.validate(closed_grasps, cylinder_target)


def _far_grasp(validator, hand='allegro', distance_m=0.5):
    model = validator.hand_model(hand)
    theta = model.pregrasp_theta(model.lower.unsqueeze(0) * 0).numpy()
    return GraspSet(hand, np.eye(3)[None], [[distance_m, 0.0, 0.0]], theta)


def test_far_away_hand_fails_with_free_flight_displacement(validator, cylinder_target):
    result, _ = validator.validate(_far_grasp(validator), cylinder_target)
    assert not result.extras['valid'][0]
    np.testing.assert_allclose(result.extras['displacement_m'][0], FREE_FLIGHT_M, atol=0.005)
    assert result.extras['penetration_m'][0] == 0.0
    assert '+x' in result.extras['failure_reason'][0] and 'limit 2 cm' in result.extras['failure_reason'][0]


def test_strict_protocol_moves_a_free_object_by_g_t2_over_2(validator, cylinder_target):
    strict = PhysicsParams(protocol='strict')
    result, _ = validator.validate(_far_grasp(validator), cylinder_target, params=strict)
    np.testing.assert_allclose(result.extras['displacement_m'][0], 0.5 * 9.81, rtol=0.01)
    assert result.extras['physics_protocol'][0] == 'strict'


def test_grasp_closed_around_a_cylinder_passes(closed_result):
    result, _ = closed_result
    valid = result.extras['valid']
    assert valid.sum() >= 2, result.extras['failure_reason']
    assert (result.extras['displacement_m'][valid] < 0.02).all()
    assert (result.extras['failure_reason'][valid] == '').all()
    assert (result.extras['penetration_m'][valid] < 0.008).all()   # includes the 3 mm squeeze


def test_same_grasps_same_verdicts(validator, cylinder_target, closed_grasps, closed_result):
    again, _ = validator.validate(closed_grasps, cylinder_target)
    np.testing.assert_array_equal(again.extras['valid'], closed_result[0].extras['valid'])
    np.testing.assert_array_equal(again.extras['displacement_m'], closed_result[0].extras['displacement_m'])


def test_deep_sunk_grasp_reports_its_penetration(validator, cylinder_target, closed_grasps, closed_result):
    index = int(np.flatnonzero(closed_result[0].extras['valid'])[0])
    sunk = closed_grasps.subset([index])
    hand = validator.hand_model('ezgripper')
    pads = hand.contact_candidates(hand.config_from_grasp_set(sunk))[0].mean(0).numpy()
    sunk.translation[0] += 0.025 * -pads / np.linalg.norm(pads)   # pads 2.5 cm toward the cylinder's centre
    result, _ = validator.validate(sunk, cylinder_target, params=PhysicsParams().with_changes(
        refinement__enabled=False))
    assert result.extras['penetration_m'][0] > 0.005


def test_refinement_moves_hand_points_onto_the_object(validator, cylinder_target, closed_grasps,
                                                      closed_result):
    from dexgrasp_physics.refinement import refine_grasps
    from dexgrasp_physics.validator import _initial_config
    hand = validator.hand_model('ezgripper')
    refinement = refine_grasps(hand, _initial_config(hand, closed_grasps), cylinder_target.geometry,
                               PhysicsParams().refinement)
    touched = refinement.active_points > 0
    assert touched.any()
    assert (refinement.loss_after[touched] < refinement.loss_before[touched]).all()
    np.testing.assert_array_equal(closed_result[0].rotation, closed_grasps.rotation)   # rotation is not in h


def test_random_rotations_give_a_set_of_both_verdicts(closed_result):
    valid = closed_result[0].extras['valid']
    assert 0 < valid.sum() < len(valid)
    assert Rotation.from_matrix(closed_result[0].rotation).magnitude().std() > 0


def test_shadowhand_closing_grasp_comes_in_palm_first_and_opposes_the_thumb(validator):
    from dexgrasp_physics.synthetic import _grasp_frame, _open_and_closed
    hand = validator.hand_model('shadowhand')
    opened, closed = _open_and_closed(hand)
    _, back_off = _grasp_frame(hand, opened, closed)
    np.testing.assert_allclose(back_off, [0.0, 1.0, 0.0], atol=1e-6)    # behind the palm, not the wrist
    thumb_opposition = hand.joint_names.index('THJ4')
    assert closed[thumb_opposition] == hand.upper[thumb_opposition] > opened[thumb_opposition]
