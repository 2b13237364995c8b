"""Grasps found by closing a hand around an object: test data for the judge, not a grasp planner.

The generator turns the open hand to a random orientation, centres its grasp region on the object, backs it
off along its approach axis until the open hand clears the object, and closes the fingers (their flexion
joints together, from open to the joint limit, each joint stopping once a link it moves touches). Some of
such grasps hold the object, which is what the benchmark and the cross-check of the judge need: grasps of
both kinds.
"""
import numpy as np
from scipy.spatial.transform import Rotation
import torch

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_model import HandModel

from .object_geometry import ObjectGeometry

BACK_OFF_M = np.linspace(0.0, 0.2, 41)       # 5 mm steps along the approach axis
CLOSING_FRACTIONS = np.linspace(0.0, 1.0, 26)
CLEARANCE_M = 0.002


def joint_fingers(hand_model: HandModel) -> np.ndarray:
    """Finger label (0 palm) of each of the hand's own joints: the label of the link the joint moves."""
    child_link = {}

    def walk(frame):
        child_link[frame.joint.name] = frame.link.name
        for child in frame.children:
            walk(child)
    walk(hand_model.chain._root)
    return np.array([hand_model.spec.finger_label(child_link[name]) for name in hand_model.joint_names])


def _open_and_closed(hand_model: HandModel) -> tuple:
    """Return the open posture (HandModel's pre-grasp) and the closed one (flexion joints at their limit).

    Each joint closes in the direction of its closing sign (HandSpec); spread joints and the wrist (which
    moves no finger on its own) stay where the open posture has them.
    """
    zeros = torch.zeros(1, hand_model.dof, dtype=hand_model.dtype)
    opened = hand_model.pregrasp_theta(zeros)[0]
    signs = hand_model.closing_signs.cpu()
    keep = (signs == 0) | torch.as_tensor(joint_fingers(hand_model) == 0)
    limit = torch.where(signs > 0, hand_model.upper, hand_model.lower)
    return opened, torch.where(keep, opened, limit)


def _config(hand_model, rotation, translation, theta) -> torch.Tensor:
    return hand_model.config_from_pose(torch.as_tensor(rotation, dtype=hand_model.dtype),
                                       torch.as_tensor(translation, dtype=hand_model.dtype),
                                       torch.as_tensor(theta, dtype=hand_model.dtype))


def _grasp_frame(hand_model, opened, closed) -> tuple:
    """Grasp centre (the pads of the half-closed hand) and unit back-off axis (against the palm's facing)."""
    half = (opened + 0.5 * (closed - opened)).unsqueeze(0)
    config = torch.cat([torch.zeros(1, 6, dtype=hand_model.dtype), half], dim=1)
    centre = hand_model.contact_candidates(config)[0].mean(0)
    # HandSpec's approach axis, not "towards the nearest palm-group point": ShadowHand's palm group holds
    # the forearm, which pointed that axis at the wrist and brought the hand in fingertips first.
    axis = -hand_model.approach_axis(config)[0]
    return centre.numpy().astype(np.float64), axis.numpy().astype(np.float64)


def _min_distance(hand_model, geometry, config) -> np.ndarray:
    points = hand_model.surface_cloud(config).points.detach().numpy()
    return geometry.approximate_signed_distance(points).min(axis=1)


def _back_off(hand_model, geometry, rotations, centre, axis, opened) -> np.ndarray:
    """Return translations that put the open hand at the first back-off where it clears the object."""
    n = len(rotations)
    base = -(rotations @ centre)
    chosen = base + BACK_OFF_M[-1] * (rotations @ axis)
    found = np.zeros(n, dtype=bool)
    for distance in BACK_OFF_M:
        translation = base + distance * (rotations @ axis)
        clear = _min_distance(hand_model, geometry,
                              _config(hand_model, rotations, translation, opened.expand(n, -1))) > CLEARANCE_M
        take = clear & ~found
        chosen[take] = translation[take]
        found |= clear
        if found.all():
            break
    return chosen


def _joint_moves_link(hand_model: HandModel) -> np.ndarray:
    """(dof, L) bool: whether each of the hand's joints moves each of its collision links."""
    above = hand_model.joints_moving_links()
    return np.array([[name in above[link] for link in hand_model.collision_links]
                     for name in hand_model.joint_names])


def _link_distance(hand_model, geometry, rotations, translations, theta) -> np.ndarray:
    """Signed distance (B, L) of each collision link to the object: the minimum over its surface points."""
    config = _config(hand_model, rotations, translations, theta)
    distance = geometry.approximate_signed_distance(hand_model.surface_cloud(config).points.numpy())
    link = hand_model.surface_link_index.numpy()
    return np.stack([distance[:, link == i].min(axis=1) for i in range(len(hand_model.collision_links))], 1)


def _close_fingers(hand_model, geometry, rotations, translations, opened, closed) -> np.ndarray:
    """Close the fingers in steps; a joint stops for good once a link it moves would touch the object.

    Fingers wrap like the underactuated EZGripper's: when a proximal link meets the object the joints
    beyond it go on closing. (Stopping a whole finger at its first touch only worked while a mis-measured
    closing sign kept the EZGripper's distal joints straight.)
    """
    moves = _joint_moves_link(hand_model)
    opened_np, closed_np = opened.numpy(), closed.numpy()
    theta = np.repeat(opened_np[None], len(rotations), axis=0)
    stopped = np.zeros(theta.shape, dtype=bool)
    for alpha in CLOSING_FRACTIONS[1:]:
        step = np.where(stopped, theta, opened_np + alpha * (closed_np - opened_np))
        for _ in range(hand_model.dof):   # each pass stops at least one more joint, or ends the step
            touching = _link_distance(hand_model, geometry, rotations, translations, step) <= 0.0
            blocked = (touching[:, None, :] & moves[None]).any(axis=-1) & ~stopped
            if not blocked.any():
                break
            stopped |= blocked
            step = np.where(stopped, theta, step)   # a touching link's joints all go back: it is clear
        theta = step
    return theta


def closing_grasps(hand_model: HandModel, geometry: ObjectGeometry, n_grasps: int, seed: int = 0,
                   rotations: np.ndarray | None = None, object_name: str = '') -> GraspSet:
    """Return ``n_grasps`` grasps found by closing the hand around the object (orientations by seed)."""
    if rotations is None:
        rotations = Rotation.random(n_grasps, random_state=seed).as_matrix()
    rotations = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    opened, closed = _open_and_closed(hand_model)
    centre, axis = _grasp_frame(hand_model, opened, closed)
    with torch.no_grad():
        translations = _back_off(hand_model, geometry, rotations, centre, axis, opened)
        theta = _close_fingers(hand_model, geometry, rotations, translations, opened, closed)
    return GraspSet(hand_model.name, rotations, translations, theta, object_name=object_name)
