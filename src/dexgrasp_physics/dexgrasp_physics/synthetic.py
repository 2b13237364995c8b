"""Grasps found by closing a hand around an object: test data for the judge, not a grasp planner.

The generator turns the open hand to a random orientation, centres its grasp region on the object, backs it
off along its approach axis until the open hand clears the object, and closes each finger (its flexion
joints together, from open to the joint limit) until it touches. About a third to a half of such grasps
hold the object, which is what the benchmark and the cross-check of the judge need: grasps of both kinds.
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


def _finger_centroids(hand_model, theta, fingers) -> dict:
    config = torch.cat([torch.zeros(1, 6, dtype=hand_model.dtype), theta.unsqueeze(0)], dim=1)
    points = hand_model.surface_cloud(config).points[0]
    labels = hand_model.surface_finger_labels
    return {label: points[labels == label].mean(0) for label in set(fingers[fingers > 0].tolist())}


def _closing_signs(hand_model, opened, fingers) -> torch.Tensor:
    """Return +1 where raising a joint moves its finger toward the other fingers, else -1.

    Measured, not assumed: on the Robotiq-3F a positive ``joint_2`` folds the finger outward.
    """
    here = _finger_centroids(hand_model, opened, fingers)
    signs = torch.ones(hand_model.dof, dtype=hand_model.dtype)
    for j, label in enumerate(fingers):
        if label == 0 or len(here) < 2:
            continue
        others = torch.stack([c for other, c in here.items() if other != label]).mean(0)
        nudged = opened.clone()
        nudged[j] += 0.05
        moved = _finger_centroids(hand_model, nudged, fingers)[label] - here[label]
        signs[j] = 1.0 if float((moved * (others - here[label])).sum()) >= 0 else -1.0
    return signs


def _open_and_closed(hand_model: HandModel) -> tuple:
    """Return the open posture (HandModel's pre-grasp) and the closed one (flexion joints at their limit)."""
    zeros = torch.zeros(1, hand_model.dof, dtype=hand_model.dtype)
    opened = hand_model.pregrasp_theta(zeros)[0]
    fingers = joint_fingers(hand_model)
    signs = _closing_signs(hand_model, opened, fingers)
    spreads = torch.tensor([n in hand_model.spec.abduction_joints for n in hand_model.joint_names])
    spreads |= torch.as_tensor(fingers == 0)
    limit = torch.where(signs > 0, hand_model.upper, hand_model.lower)
    return opened, torch.where(spreads, opened, limit)


def _config(hand_model, rotation, translation, theta) -> torch.Tensor:
    return hand_model.config_from_pose(torch.as_tensor(rotation, dtype=hand_model.dtype),
                                       torch.as_tensor(translation, dtype=hand_model.dtype),
                                       torch.as_tensor(theta, dtype=hand_model.dtype))


def _grasp_frame(hand_model, opened, closed) -> tuple:
    """Grasp centre and unit approach axis (centre -> nearest palm surface) in the base frame."""
    half = (opened + 0.5 * (closed - opened)).unsqueeze(0)
    config = torch.cat([torch.zeros(1, 6, dtype=hand_model.dtype), half], dim=1)
    centre = hand_model.contact_candidates(config)[0].mean(0)
    cloud = hand_model.surface_cloud(config)
    palm = cloud.points[0][cloud.finger_labels == 0]
    nearest = palm[(palm - centre).norm(dim=1).argsort()[:max(8, len(palm) // 10)]].mean(0)
    axis = (nearest - centre) / (nearest - centre).norm().clamp(min=1e-9)
    return centre.numpy().astype(np.float64), axis.numpy().astype(np.float64)


def _min_distance(hand_model, geometry, config, labels=None) -> np.ndarray:
    points = hand_model.surface_cloud(config).points.detach().numpy()
    distance = geometry.approximate_signed_distance(points)                       # (B, N)
    if labels is None:
        return distance.min(axis=1)
    finger = hand_model.surface_finger_labels.numpy()
    return np.stack([np.where(finger == label, distance, np.inf).min(axis=1) for label in labels], axis=1)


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


def _close_fingers(hand_model, geometry, rotations, translations, opened, closed) -> np.ndarray:
    """Close every finger to the last fraction before it touches the object (or fully)."""
    n = len(rotations)
    fingers = joint_fingers(hand_model)
    labels = sorted(set(fingers[fingers > 0]))
    fraction = np.full((n, len(labels)), CLOSING_FRACTIONS[-1])
    touched = np.zeros((n, len(labels)), dtype=bool)
    previous = np.zeros(len(labels))
    for alpha in CLOSING_FRACTIONS:
        theta = (opened + alpha * (closed - opened)).expand(n, -1)
        config = _config(hand_model, rotations, translations, theta)
        distance = _min_distance(hand_model, geometry, config, labels)
        newly = (distance <= 0.0) & ~touched
        fraction[newly] = np.broadcast_to(previous, fraction.shape)[newly]
        touched |= newly
        previous = np.full(len(labels), alpha)
    per_joint = np.zeros((n, hand_model.dof))
    for column, label in enumerate(labels):
        per_joint[:, fingers == label] = fraction[:, column:column + 1]
    opened_np, closed_np = opened.numpy(), closed.numpy()
    return opened_np + per_joint * (closed_np - opened_np)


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
