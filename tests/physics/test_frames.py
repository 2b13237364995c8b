"""Frame independence of the Physics Discriminator.

The same object and grasps anywhere in the frame give the same verdicts, and the refined grasps come back in
the input frame.
"""
import numpy as np
import pytest
import trimesh

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.objects import sample_object_cloud
from dexgrasp_physics.synthetic import closing_grasps
from dexgrasp_physics.validator import frame_offset

OFFSETS = ([2.0, 0.0, 0.0], [0.0, -5.0, 0.0], [100.0, 0.0, 0.0], [3.3, -4.6, 2.2])


def _shifted(grasps: GraspSet, offset) -> GraspSet:
    return GraspSet(grasps.hand, grasps.rotation, grasps.translation + offset, grasps.theta)


@pytest.fixture(scope='module')
def at_origin(validator, cylinder_target):
    grasps = closing_grasps(validator.hand_model('ezgripper'), cylinder_target.geometry, 8, seed=0)
    result, _ = validator.validate(grasps, cylinder_target)
    assert result.extras['valid'].any()
    return grasps, result


@pytest.mark.parametrize('offset', OFFSETS)
def test_a_mesh_anywhere_in_the_frame_gives_the_same_verdicts(validator, cylinder, at_origin, offset):
    grasps, reference = at_origin
    offset = np.asarray(offset)
    mesh = cylinder.copy()
    mesh.apply_translation(offset)
    target = validator.prepare_object(mesh=mesh)
    np.testing.assert_array_equal(target.origin_m, np.round(offset))
    result, details = validator.validate(_shifted(grasps, offset), target)
    np.testing.assert_array_equal(result.extras['valid'], reference.extras['valid'])
    # Whole-metre offsets are exact; a residual one moves the float32 hand kinematics by micrometres.
    np.testing.assert_allclose(result.translation, reference.translation + offset, atol=1e-4)
    np.testing.assert_allclose(result.theta, reference.theta, atol=1e-3)
    held = reference.extras['valid']          # a dropped object's flight is chaotic; a held one's is not
    np.testing.assert_allclose(result.extras['displacement_m'][held],
                               reference.extras['displacement_m'][held], atol=2e-3)
    np.testing.assert_allclose(details.refined_config[:, :3], result.translation, atol=1e-9)


def test_a_cloud_100_m_away_gives_the_same_verdicts(validator, cylinder):
    points = sample_object_cloud(cylinder, 1024, 0).points.astype(np.float64)
    near = validator.prepare_object(cloud=points)
    far = validator.prepare_object(cloud=points + [100.0, 0.0, 0.0])
    assert not near.origin_m.any() and far.origin_m.tolist() == [100.0, 0.0, 0.0]
    grasps = closing_grasps(validator.hand_model('ezgripper'), near.geometry, 6, seed=1)
    reference, _ = validator.validate(grasps, near)
    result, _ = validator.validate(_shifted(grasps, [100.0, 0.0, 0.0]), far)
    np.testing.assert_array_equal(result.extras['valid'], reference.extras['valid'])
    np.testing.assert_allclose(result.translation, reference.translation + [100.0, 0.0, 0.0], atol=1e-6)


def test_frame_offset_is_whole_metres_and_zero_near_the_origin():
    box = trimesh.creation.box([0.1, 0.2, 0.3]).vertices
    assert not frame_offset(box + [0.45, -0.3, 0.0]).any()
    assert frame_offset(box + [2.4, -0.6, 99.7]).tolist() == [2.0, -1.0, 100.0]


def test_more_grasps_than_the_cap_are_refused_before_any_work(cylinder_target):
    from dexgrasp_physics.params import PhysicsParams
    from dexgrasp_physics.validator import GraspInputError, PhysicsValidator
    judge = PhysicsValidator(PhysicsParams(), workers=1, max_grasps=4)
    try:
        grasps = GraspSet('ezgripper', np.tile(np.eye(3), (5, 1, 1)), np.zeros((5, 3)),
                          np.zeros((5, judge.hand_model('ezgripper').dof)))
        with pytest.raises(GraspInputError, match='5 grasps in one request; at most 4'):
            judge.validate(grasps, cylinder_target)
        assert judge.pool.workers == 1
    finally:
        judge.close()


def test_joints_beyond_a_turn_and_meshes_in_millimetres_are_refused(validator, cylinder, cylinder_target):
    from dexgrasp_physics.validator import GraspInputError, ObjectInputError
    dof = validator.hand_model('ezgripper').dof
    for angle in (1000.0, 1e300):
        grasps = GraspSet('ezgripper', np.eye(3)[None], np.zeros((1, 3)), np.full((1, dof), angle))
        with pytest.raises(GraspInputError, match='rad; expected radians'):
            validator.validate(grasps, cylinder_target)
    millimetres = cylinder.copy()
    millimetres.apply_scale(1000.0)
    with pytest.raises(ObjectInputError, match=r'120 m across; .* \(vertices in millimetres\?'):
        validator.prepare_object(mesh=millimetres)


def test_a_mesh_far_from_its_cloud_is_refused(cylinder):
    from dexgrasp_physics.validator import check_mesh_near_cloud, MAX_MESH_CLOUD_GAP_M, ObjectInputError
    cloud = np.asarray(cylinder.sample(500))
    check_mesh_near_cloud(cylinder, cloud)
    check_mesh_near_cloud(cylinder, cloud[cloud[:, 0] > 0] + [MAX_MESH_CLOUD_GAP_M / 2, 0, 0])  # a noisy view
    with pytest.raises(ObjectInputError, match=r'the mesh lies 9.9\d* m from the cloud'):
        check_mesh_near_cloud(cylinder, cloud + [10.0, 0.0, 0.0])
    millimetres = cylinder.copy()
    millimetres.apply_scale(1000.0)
    with pytest.raises(ObjectInputError, match='millimetres'):
        check_mesh_near_cloud(millimetres, cloud)
