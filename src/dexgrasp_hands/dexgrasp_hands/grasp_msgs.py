"""dexgrasp_msgs/GraspArray <-> GraspSet, shared by every node so that all speak the same convention.

Pose: ``Grasp.pose`` is the hand base link in ``header.frame_id``; ``posture`` names the hand's own URDF
joints (any order on input; HandModel order on output). Quality fields travel in ``GraspSet.extras``:
``physics_checked``, ``valid``, ``displacement_m`` (N, 6), ``penetration_m``, ``failure_reason``,
``affordance_distance_m``, ``contact_points``, ``score``.

Approach (for an arm planner, as ``moveit_msgs/Grasp.pre_grasp_approach``): with the hand's ``HandModel``,
``approach_direction`` is the way the palm faces at the grasp (``HandModel.approach_axis``), and
``pregrasp_pose`` is ``pose`` moved back along it by ``approach_distance_m`` (default 10 cm), orientation
kept; the arm moves the hand there with ``pregrasp_posture``, then straight along the direction to
``pose``, then closes to ``posture``.
"""
import numpy as np
from dexgrasp_msgs.msg import Grasp, GraspArray
from geometry_msgs.msg import Pose, Vector3
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from .grasp_set import GraspSet
from .hand_specs import hand_spec, UnknownHand

UNSET_HAND_CLASS = 0    # a Grasp's hand_class as constructed; also EZGripper's class, so never refused

TEST_DIRECTIONS = ('+x', '-x', '+y', '-y', '+z', '-z')
APPROACH_DISTANCE_M = 0.10      # a straight 10 cm approach: clear of the object with the fingers opened


class GraspMessageError(ValueError):
    """A GraspArray that cannot be read: mixed hands, unknown or missing joints, bad numbers."""


def _pose_msg(rotation: np.ndarray, translation: np.ndarray) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in translation)
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = x, y, z, w
    return pose


def _joint_state(header: Header, names, positions) -> JointState:
    return JointState(header=header, name=list(names), position=[float(v) for v in positions])


def approach_directions(grasps: GraspSet, hand_model) -> np.ndarray:
    """Return each grasp's unit approach direction (N, 3): the way the palm faces, in the grasps' frame."""
    import torch
    with torch.no_grad():
        axes = hand_model.approach_axis(hand_model.config_from_grasp_set(grasps)).double().cpu().numpy()
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def grasp_set_to_msg(grasps: GraspSet, joint_names, header: Header, request_id: str = '',
                     pregrasp_theta: np.ndarray | None = None, hand_model=None,
                     approach_distance_m: float = APPROACH_DISTANCE_M) -> GraspArray:
    """Pack a GraspSet into a GraspArray stamped with ``header``; with ``hand_model``, the approach too."""
    spec = hand_spec(grasps.hand)
    extras = grasps.extras
    array = GraspArray(header=header, request_id=request_id)
    directions = approach_directions(grasps, hand_model) if hand_model is not None and len(grasps) else None
    for i in range(len(grasps)):
        grasp = Grasp(id=i, hand_name=spec.name, hand_class=spec.class_id)
        grasp.pose.header = header
        grasp.pose.pose = _pose_msg(grasps.rotation[i], grasps.translation[i])
        grasp.posture = _joint_state(header, joint_names, grasps.theta[i])
        opened = pregrasp_theta[i] if pregrasp_theta is not None else grasps.theta[i]
        grasp.pregrasp_posture = _joint_state(header, joint_names, opened)
        if directions is not None:
            _fill_approach(grasp, header, grasps.rotation[i], grasps.translation[i], directions[i],
                           approach_distance_m)
        _fill_quality(grasp.quality, extras, i)
        if 'id' in extras:
            grasp.id = int(extras['id'][i])
        array.grasps.append(grasp)
    return array


def _fill_approach(grasp: Grasp, header: Header, rotation: np.ndarray, translation: np.ndarray,
                   direction: np.ndarray, distance_m: float) -> None:
    grasp.approach_direction.header = header
    x, y, z = (float(v) for v in direction)
    grasp.approach_direction.vector = Vector3(x=x, y=y, z=z)
    grasp.approach_distance_m = float(distance_m)
    grasp.pregrasp_pose.header = header
    grasp.pregrasp_pose.pose = _pose_msg(rotation, np.asarray(translation) - distance_m * direction)


def _fill_quality(quality, extras: dict, i: int) -> None:
    if 'physics_checked' in extras:
        quality.physics_checked = bool(extras['physics_checked'][i])
        quality.physics_valid = bool(extras['valid'][i])
        quality.physics_protocol = str(extras.get('physics_protocol', [''] * (i + 1))[i])
        quality.test_directions = list(TEST_DIRECTIONS)
        quality.displacement_m = [float(v) for v in extras['displacement_m'][i]]
        quality.max_penetration_m = float(extras['penetration_m'][i])
        quality.failure_reason = str(extras.get('failure_reason', [''] * (i + 1))[i])
    if 'affordance_distance_m' in extras:
        quality.affordance_checked = True
        quality.affordance_distance_m = float(extras['affordance_distance_m'][i])
        quality.contact_points = int(extras['contact_points'][i])
    if 'score' in extras:
        quality.score = float(extras['score'][i])


def msg_to_grasp_set(array: GraspArray, joint_names) -> GraspSet:
    """Read a GraspArray of one hand into a GraspSet with joints in ``joint_names`` order."""
    if not array.grasps:
        raise GraspMessageError('grasp array is empty')
    hands = {g.hand_name for g in array.grasps}
    if len(hands) != 1:
        raise GraspMessageError(f'grasp array mixes hands {sorted(hands)}; send one hand per request')
    hand = hand_spec(hands.pop()).name
    rotations, translations, thetas, ids = [], [], [], []
    for grasp in array.grasps:
        _check_hand_class(grasp, hand)
        thetas.append(_joints_in_order(grasp, joint_names))
        pose = grasp.pose.pose
        quaternion = [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]
        if not np.isfinite(quaternion).all() or np.linalg.norm(quaternion) < 1e-6:
            raise GraspMessageError(f'grasp {grasp.id}: orientation {quaternion} is not a rotation')
        rotations.append(Rotation.from_quat(quaternion).as_matrix())
        translations.append([pose.position.x, pose.position.y, pose.position.z])
        ids.append(grasp.id)
    try:
        return GraspSet(hand, np.array(rotations), np.array(translations), np.array(thetas),
                        frame_id=array.header.frame_id, extras={'id': np.array(ids)})
    except ValueError as error:
        raise GraspMessageError(str(error)) from error


def _check_hand_class(grasp: Grasp, hand: str) -> None:
    """Refuse a hand_class naming another hand than hand_name (0 passes: it is also the unset default)."""
    expected = hand_spec(hand).class_id
    if grasp.hand_class in (expected, UNSET_HAND_CLASS):
        return
    try:
        named = f'the class of {hand_spec(int(grasp.hand_class)).name}'
    except UnknownHand:
        named = 'no hand'
    raise GraspMessageError(f'grasp {grasp.id}: hand_class {grasp.hand_class} is {named}, but hand_name is '
                            f'{hand} (class {expected}); send the two in agreement, or hand_class 0')


def _joints_in_order(grasp: Grasp, joint_names) -> list:
    names = list(grasp.posture.name)
    positions = list(grasp.posture.position)
    if len(names) != len(positions):
        raise GraspMessageError(f'grasp {grasp.id}: posture has {len(names)} names and {len(positions)} '
                                'positions')
    unknown = sorted(set(names) - set(joint_names))
    missing = [name for name in joint_names if name not in names]
    if unknown or missing:
        raise GraspMessageError(f'grasp {grasp.id} ({grasp.hand_name}): posture joints do not match '
                                'the hand; '
                                f'unknown {unknown}, missing {missing}; expected {len(joint_names)} joints')
    by_name = dict(zip(names, positions))
    return [by_name[name] for name in joint_names]
