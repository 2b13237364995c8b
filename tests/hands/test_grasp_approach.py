"""Arm-ready grasps: the approach direction, distance and pre-grasp pose that GraspArray messages carry."""
import numpy as np
import pytest
import torch
from std_msgs.msg import Header
from scipy.spatial.transform import Rotation

from dexgrasp_hands.grasp_msgs import APPROACH_DISTANCE_M, grasp_set_to_msg, msg_to_grasp_set
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_model import HandModel


def _grasps(model, n=3, seed=0):
    rng = np.random.default_rng(seed)
    rotations = Rotation.random(n, random_state=seed).as_matrix()
    return GraspSet(model.name, rotations, rng.normal(scale=0.1, size=(n, 3)), np.zeros((n, model.dof)))


@pytest.mark.parametrize('hand', ['allegro', 'barrett'])
def test_the_approach_is_the_palm_facing_and_the_pregrasp_pose_backs_off_along_it(hand):
    model = HandModel(hand)
    grasps = _grasps(model)
    header = Header(frame_id='head_camera')
    array = grasp_set_to_msg(grasps, model.joint_names, header, 'r', hand_model=model)
    with torch.no_grad():
        palm = model.approach_axis(model.config_from_grasp_set(grasps)).double().numpy()
    for i, grasp in enumerate(array.grasps):
        direction = np.array([grasp.approach_direction.vector.x, grasp.approach_direction.vector.y,
                              grasp.approach_direction.vector.z])
        assert grasp.approach_direction.header.frame_id == 'head_camera'
        assert grasp.pregrasp_pose.header.frame_id == 'head_camera'
        assert np.linalg.norm(direction) == pytest.approx(1.0)
        assert np.allclose(direction, palm[i] / np.linalg.norm(palm[i]), atol=1e-6)
        assert grasp.approach_distance_m == pytest.approx(APPROACH_DISTANCE_M)
        at = grasp.pose.pose.position
        before = grasp.pregrasp_pose.pose.position
        moved = np.array([at.x - before.x, at.y - before.y, at.z - before.z])
        assert np.allclose(moved, APPROACH_DISTANCE_M * direction, atol=1e-9)
        assert grasp.pregrasp_pose.pose.orientation == grasp.pose.pose.orientation
    # the reading side ignores the approach: the grasps come back as they went
    back = msg_to_grasp_set(array, model.joint_names)
    assert np.allclose(back.translation, grasps.translation) and np.allclose(back.rotation, grasps.rotation)


def test_without_a_hand_model_the_approach_is_left_unknown():
    model = HandModel('ezgripper')
    array = grasp_set_to_msg(_grasps(model, 1), model.joint_names, Header(frame_id='object'))
    grasp = array.grasps[0]
    assert grasp.approach_distance_m == 0.0
    assert (grasp.approach_direction.vector.x, grasp.approach_direction.vector.y,
            grasp.approach_direction.vector.z) == (0.0, 0.0, 0.0)
