"""Bad input gets a clear error; the reconstruction makes a closed mesh close to the truth."""
import numpy as np
import pytest
import trimesh

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_specs import UnknownHand
from dexgrasp_hands.objects import sample_object_cloud
from dexgrasp_physics.collision import DecompositionError, convex_pieces
from dexgrasp_physics.params import ParameterError, PhysicsParams
from dexgrasp_physics.reconstruction import chamfer_mm, ReconstructionError, reconstruct_mesh
from dexgrasp_physics.validator import GraspInputError


def test_wrong_joint_count_is_refused(validator, cylinder_target):
    grasps = GraspSet('allegro', np.eye(3)[None], [[0.3, 0, 0]], np.zeros((1, 15)))
    with pytest.raises(GraspInputError, match='need 16 joint angles'):
        validator.validate(grasps, cylinder_target)


def test_nan_grasp_is_refused():
    with pytest.raises(ValueError, match='NaN'):
        GraspSet('allegro', np.eye(3)[None], [[np.nan, 0, 0]], np.zeros((1, 16)))


def test_unknown_hand_is_refused(validator):
    with pytest.raises(UnknownHand, match='expected one of'):
        validator.hand_model('pr2_gripper')


@pytest.mark.parametrize('points, message', [
    (np.zeros((0, 3)), 'has 0 points'),
    (np.zeros((500, 3)), 'degenerate'),
    (np.c_[np.random.default_rng(0).random((500, 2)), np.zeros(500)], 'degenerate'),
    (np.full((500, 3), np.nan), 'NaN'),
])
def test_bad_clouds_are_refused(points, message):
    with pytest.raises(ReconstructionError, match=message):
        reconstruct_mesh(points)


def test_flat_mesh_cannot_be_decomposed(tmp_path):
    flat = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2]])
    with pytest.raises(DecompositionError, match='flat or degenerate'):
        convex_pieces(flat, tmp_path)
    with pytest.raises(DecompositionError, match='0 faces'):
        convex_pieces(trimesh.Trimesh(), tmp_path)


def test_bad_parameters_are_refused():
    with pytest.raises(ParameterError, match='protocol'):
        PhysicsParams(protocol='gentle')
    with pytest.raises(ParameterError, match='threshold'):
        PhysicsParams(threshold_m=-1.0)


def test_decomposition_is_cached_by_mesh_hash(cylinder, tmp_path):
    first = convex_pieces(cylinder, tmp_path)
    files = list((tmp_path / 'coacd').glob('*.npz'))
    assert len(files) == 1 and first.mesh_hash in files[0].name
    second = convex_pieces(cylinder, tmp_path)
    assert second.mesh_hash == first.mesh_hash and len(second) == len(first)


def test_reconstruction_from_a_cloud_is_closed_and_close(cylinder):
    cloud = sample_object_cloud(cylinder, 2048, seed=0).points
    mesh, method = reconstruct_mesh(cloud)
    assert mesh.is_watertight, method
    assert chamfer_mm(mesh, cylinder) < 3.0
