"""HandSpec's closing signs and approach axes against the geometry they were derived from."""
import pytest
import torch

from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.hand_specs import CLOSING_RULE_REACH_M, HAND_NAMES, hand_spec

MIN_TIP_SPEED_M_PER_RAD = 0.005    # below this a joint barely moves its fingertip in that posture: no verdict


@pytest.fixture(scope='module', params=HAND_NAMES)
def model(request):
    return HandModel(request.param, dtype=torch.float64, n_surface_points=512)


def _config(model, theta):
    return torch.cat([torch.zeros(1, 6, dtype=model.dtype), theta.view(1, -1)], dim=1)


def _link_centroid(model, theta, link_index):
    cloud = model.surface_cloud(_config(model, theta))
    return cloud.points[0][model.surface_link_index == link_index].mean(0)


def _rule_says(model, theta, joint):
    """Return (+1 | -1, tip speed): whether raising ``joint`` moves its fingertip toward the grasp point.

    The fingertip is the link it moves farthest from the palm centre; the grasp point is the palm centre
    plus CLOSING_RULE_REACH_M along the approach axis (the rule in hand_specs' docstring).
    """
    palm_index = model.collision_links.index(model.spec.palm_link)
    palm = _link_centroid(model, theta, palm_index)
    grasp_point = palm + CLOSING_RULE_REACH_M * model.approach_axis(_config(model, theta))[0]
    above = model.joints_moving_links()
    moved = [i for i, link in enumerate(model.collision_links) if joint in above[link]]
    tip = max(moved, key=lambda i: float((_link_centroid(model, theta, i) - palm).norm()))
    nudged = theta.clone()
    nudged[model.joint_names.index(joint)] += 1e-4
    velocity = (_link_centroid(model, nudged, tip) - _link_centroid(model, theta, tip)) / 1e-4
    toward = grasp_point - _link_centroid(model, theta, tip)
    return (1 if float(velocity @ toward) > 0 else -1), float(velocity.norm())


def test_every_joint_is_a_flexion_joint_or_a_spread_joint(model):
    flexion = {joint for joint, _ in model.spec.closing_signs}
    assert flexion | set(model.spec.abduction_joints) == set(model.joint_names)
    assert not flexion & set(model.spec.abduction_joints)
    assert all(sign in (-1, 1) for _, sign in model.spec.closing_signs)


@pytest.mark.parametrize('posture', ['middle of the range', 'straight'])
def test_closing_sign_table_follows_the_geometric_rule(model, posture):
    middle = (model.lower + model.upper) / 2
    theta = middle if posture == 'middle of the range' else model.clamp_theta(torch.zeros_like(middle))
    checked = 0
    for joint, sign in model.spec.closing_signs:
        measured, speed = _rule_says(model, theta, joint)
        if speed < MIN_TIP_SPEED_M_PER_RAD:
            assert posture == 'straight', f'{joint} does not move its fingertip mid-range'
            continue
        assert measured == sign, f'{model.name} {joint}: the table says {sign:+d}, the geometry {measured:+d}'
        checked += 1
    assert checked >= len(model.spec.closing_signs) - 1   # straight: ShadowHand THJ5 only rolls the thumb


def test_known_closing_directions():
    assert hand_spec('shadowhand').closing_sign('THJ4') == 1            # Shadow docs: opposition is positive
    assert hand_spec('robotiq_3finger').closing_sign('gripper_fingerA_joint_2') == -1
    assert hand_spec('barrett').closing_sign('bh_j11_joint') == 0       # a spread joint
    with pytest.raises(KeyError):
        hand_spec('allegro').closing_sign('no_such_joint')


def test_pads_face_the_grasp_point_in_the_open_hand(model):
    zero = torch.zeros(1, model.dof, dtype=model.dtype)
    config = _config(model, model.pregrasp_theta(zero)[0])
    cloud = model.surface_cloud(config)
    palm = cloud.points[0][model.surface_link_index == model.collision_links.index(model.spec.palm_link)]
    grasp_point = palm.mean(0) + CLOSING_RULE_REACH_M * model.approach_axis(config)[0]
    pads = model.pad_index()
    toward = grasp_point - cloud.points[0][pads]
    facing = (cloud.normals[0][pads] * toward).sum(-1) / toward.norm(dim=-1)
    assert (facing > 0).double().mean() > 0.85          # Robotiq-3F was 0.14 when positive meant closing
    for label in range(1, len(model.spec.finger_names)):
        assert facing[model.surface_finger_labels[pads] == label].mean() > 0.15


def test_approach_axis_points_from_the_palm_to_the_pads(model):
    config = _config(model, model.pregrasp_theta(torch.zeros(1, model.dof, dtype=model.dtype))[0])
    palm = _link_centroid(model, config[0, 6:], model.collision_links.index(model.spec.palm_link))
    pads = model.contact_candidates(config)[0].mean(0)
    axis = model.approach_axis(config)[0]
    assert torch.isclose(axis.norm(), torch.ones((), dtype=model.dtype))
    assert float((pads - palm) @ axis) > 0.003   # the flat open ShadowHand: 5 mm


def test_pregrasp_never_closes_a_joint_past_the_grasp(model):
    theta = model.random_theta(64, torch.Generator().manual_seed(0))
    opened = model.pregrasp_theta(theta)
    signs = model.closing_signs + model.scissor_signs
    assert (signs * (opened - theta) <= 1e-12).all()                       # closing joints only open
    assert torch.equal(opened[:, signs == 0], theta[:, signs == 0])        # other spreads kept
    assert torch.equal(opened, model.clamp_theta(opened))


def _tip_index(model, joint):
    """Return the collision link that ``joint`` moves farthest from the palm (its fingertip)."""
    theta = model.clamp_theta(torch.zeros(model.dof, dtype=model.dtype))
    palm = _link_centroid(model, theta, model.collision_links.index(model.spec.palm_link))
    above = model.joints_moving_links()
    moved = [i for i, link in enumerate(model.collision_links) if joint in above[link]]
    return max(moved, key=lambda i: float((_link_centroid(model, theta, i) - palm).norm()))


def test_scissor_joints_close_their_fingers_onto_each_other():
    model = HandModel('robotiq_3finger', dtype=torch.float64, n_surface_points=512)
    assert model.spec.grasp_modes == ('flexion', 'scissor')
    assert set(dict(model.spec.scissor_joints)) <= set(model.spec.abduction_joints)
    tips = {joint: _tip_index(model, joint) for joint, _ in model.spec.scissor_joints}
    theta = (model.lower + model.upper) / 2
    for joint, sign in model.spec.scissor_joints:
        other = next(tip for other_joint, tip in tips.items() if other_joint != joint)
        gap = float((_link_centroid(model, theta, tips[joint]) - _link_centroid(model, theta, other)).norm())
        nudged = theta.clone()
        nudged[model.joint_names.index(joint)] += sign * 0.05
        moved = _link_centroid(model, nudged, tips[joint])
        closer = float((moved - _link_centroid(model, theta, other)).norm())
        assert closer < gap - 0.002, f'{joint}: turning it by {sign:+d} does not close on the other finger'


def test_scissor_pads_face_the_other_finger():
    model = HandModel('robotiq_3finger', dtype=torch.float64, n_surface_points=512)
    cloud = model.surface_cloud(_config(model, model.clamp_theta(torch.zeros(model.dof, dtype=model.dtype))))
    pads = model.pad_index('scissor')
    labels = model.surface_finger_labels[pads]
    assert set(labels.tolist()) == {2, 3}                                 # fingers B and C only
    points, normals = cloud.points[0][pads], cloud.normals[0][pads]
    for label, other in ((2, 3), (3, 2)):
        toward = points[labels == other].mean(0) - points[labels == label]
        facing = (normals[labels == label] * toward).sum(-1) / toward.norm(dim=-1)
        assert (facing > 0).double().mean() > 0.85


def test_robotiq_flexion_alone_cannot_pinch_a_small_object():
    """Why the scissor mode exists: the closed-most flexion posture leaves A and B/C far apart."""
    model = HandModel('robotiq_3finger', dtype=torch.float64, n_surface_points=512)
    signs = model.closing_signs
    closed = torch.where(signs < 0, model.lower, torch.where(signs > 0, model.upper, torch.zeros_like(signs)))
    cloud = model.surface_cloud(_config(model, closed))
    pads = model.pad_index()
    points, labels = cloud.points[0][pads], model.surface_finger_labels[pads]
    aperture = torch.cdist(points[labels == 1], points[labels != 1]).min()
    assert aperture > 0.06


def test_hands_without_a_mode_say_so():
    model = HandModel('allegro', n_surface_points=256)
    assert model.spec.grasp_modes == ('flexion',)
    with pytest.raises(ValueError, match="no grasp mode 'scissor'"):
        model.pad_index('scissor')
