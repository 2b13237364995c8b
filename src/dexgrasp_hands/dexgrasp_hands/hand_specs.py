"""The five MultiDex hands: names, class ids (paper order) and the finger label of every link.

Finger labels (0 = palm/base, then one label per finger), used for the labelled hand point cloud:

=========== ==================================================================================
hand        labels
=========== ==================================================================================
ezgripper   0 palm, 1 finger 1 (``*_1`` links), 2 finger 2 (``*_2`` links)
barrett     0 palm, 1 finger 1 (``bh_finger_1*``), 2 finger 2 (``bh_finger_2*``), 3 thumb (``bh_finger_3*``)
robotiq_3f  0 palm, 1 finger A, 2 finger B, 3 finger C (``gripper_finger{A,B,C}_*``)
allegro     0 base, 1 index (``link_0-3``), 2 middle (``link_4-7``), 3 ring (``link_8-11``),
            4 thumb (``link_12-15``)
shadowhand  0 forearm/wrist/palm, 1 first (``ff*``), 2 middle (``mf*``), 3 ring (``rf*``), 4 little (``lf*``),
            5 thumb (``th*``)
=========== ==================================================================================

Closing signs and approach axes (``HandSpec.closing_signs``, ``HandSpec.approach_axis``) are the one source
of truth for "which way closes a finger" and "which way the palm faces"; HandModel (finger pads, pre-grasp),
the dataset's initialization and the physics package's synthetic grasps all read them from here.

The closing signs were derived once, geometrically, and written down: with every joint at the middle of
its range, a joint closes in the direction that moves its fingertip (the centroid of the farthest link it
moves) toward the grasp point, the palm centre plus 10 cm along the approach axis, i.e. toward the palm
and along the palm normal at once. ``tests/hands/test_hand_specs.py`` recomputes the rule, so the table
cannot rot. It agrees with the ShadowHand documentation (THJ4, the thumb's opposition, closes positive)
and shows that every Robotiq-3F flexion joint closes *negative*: a positive ``joint_2`` folds the finger
outward (its range, 0 to 1.22 rad, only opens the finger from its closed-most position).

Grasp modes (``GRASP_MODES``) name which joints close a grasp and so which finger surfaces carry its contacts:
``flexion`` (every hand) closes the flexion joints and touches with the finger pads; ``scissor`` closes the
``scissor_joints`` (spread joints that turn two fingers toward each other) and touches with the fingers'
facing flanks. Only the Robotiq-3F has it: with its flexion joints at their closed-most limits the
fingertips of A and of B/C stay about 8 cm apart, so a lemon or a small cube can only be held the way the
real gripper's scissor mode holds it, pinched between fingers B and C. A scissor joint closes in the
direction that moves its fingertip toward the other scissor finger's tip (tested like the closing signs).
"""
from dataclasses import dataclass, field
import re

VIRTUAL_JOINTS = ('move_x', 'move_y', 'move_z', 'rot_r', 'rot_p', 'rot_y')
POSE_DIM = 27          # h = (t, theta): 3 + 24, ShadowHand has the most joints
MAX_FINGER_LABEL = 8
CLOSING_RULE_REACH_M = 0.10   # the closing rule's grasp point lies this far in front of the palm (above)
GRASP_MODES = ('flexion', 'scissor')


def _closing(sign: int, *joints: str) -> tuple:
    """Return the (joint, sign) pairs of joints that all close in the direction ``sign``."""
    return tuple((joint, sign) for joint in joints)


@dataclass(frozen=True)
class HandSpec:
    """Static facts about one hand; the kinematics are read from its URDF by HandModel."""

    name: str
    class_id: int
    display_name: str
    urdf: str                          # relative to the assets folder
    base_link: str                     # the link after the six virtual joints
    finger_patterns: tuple             # (regex over link names, label), first match wins; else 0
    palm_link: str                     # the link ``approach_axis`` is expressed in
    approach_axis: tuple               # unit vector in ``palm_link``'s frame: the way the palm faces
    closing_signs: tuple               # (joint, +1 | -1): the direction that closes each flexion joint
    abduction_joints: tuple = ()       # joints that spread fingers; kept as-is in the pre-grasp posture
    ignored_collision_links: tuple = ()  # links whose collision geometry is not part of the hand
    finger_names: tuple = field(default=())
    scissor_joints: tuple = ()         # (spread joint, +1 | -1): turns two fingers onto each other (above)

    def finger_label(self, link_name: str) -> int:
        """Return the finger label of ``link_name`` (0 for palm/base links)."""
        for pattern, label in self.finger_patterns:
            if re.search(pattern, link_name):
                return label
        return 0

    def closing_sign(self, joint_name: str) -> int:
        """Return +1 or -1, the direction that closes flexion joint ``joint_name``; 0 for spread joints."""
        for joint, sign in self.closing_signs:
            if joint == joint_name:
                return sign
        if joint_name in self.abduction_joints:
            return 0
        raise KeyError(f'{self.name}: joint {joint_name!r} has no closing sign and is no abduction joint')

    def scissor_sign(self, joint_name: str) -> int:
        """Return +1 or -1, the direction that closes scissor joint ``joint_name``; 0 for other joints."""
        return dict(self.scissor_joints).get(joint_name, 0)

    @property
    def grasp_modes(self) -> tuple:
        """Return the grasp modes this hand has: always 'flexion', and 'scissor' with scissor joints."""
        return ('flexion', 'scissor') if self.scissor_joints else ('flexion',)


HAND_SPECS = {
    'ezgripper': HandSpec(
        name='ezgripper', class_id=0, display_name='EZGripper', urdf='hands/ezgripper/ezgripper.urdf',
        base_link='base_link',
        finger_patterns=((r'finger_L\d_1$', 1), (r'finger_L\d_2$', 2)),
        # The fingers' pads face each other; the palm faces along the fingers, +x.
        palm_link='left_ezgripper_palm_link', approach_axis=(1.0, 0.0, 0.0),
        closing_signs=_closing(+1, 'left_ezgripper_knuckle_palm_L1_1', 'left_ezgripper_knuckle_L1_L2_1',
                               'left_ezgripper_knuckle_palm_L1_2', 'left_ezgripper_knuckle_L1_L2_2'),
        # base_link carries a 0.42 m cylinder: the stand of the standalone gripper, not the gripper.
        ignored_collision_links=('base_link',),
        finger_names=('palm', 'finger 1', 'finger 2')),
    'barrett': HandSpec(
        name='barrett', class_id=1, display_name='Barrett', urdf='hands/barrett/barrett.urdf',
        base_link='bh_base_link',
        finger_patterns=((r'bh_finger_1\d', 1), (r'bh_finger_2\d', 2), (r'bh_finger_3\d', 3)),
        palm_link='bh_base_link', approach_axis=(0.0, 0.0, 1.0),
        closing_signs=_closing(+1, 'bh_j12_joint', 'bh_j13_joint', 'bh_j22_joint', 'bh_j23_joint',
                               'bh_j32_joint', 'bh_j33_joint'),
        abduction_joints=('bh_j11_joint', 'bh_j21_joint'),
        finger_names=('palm', 'finger 1', 'finger 2', 'thumb')),
    'robotiq_3finger': HandSpec(
        name='robotiq_3finger', class_id=2, display_name='Robotiq-3F',
        urdf='hands/robotiq_3finger/robotiq_3finger.urdf', base_link='palm_base',
        finger_patterns=((r'fingerA', 1), (r'fingerB', 2), (r'fingerC', 3)),
        palm_link='gripper_palm', approach_axis=(0.0, 0.0, 1.0),
        # Negative closes: see the module docstring.
        closing_signs=_closing(-1, *(f'gripper_finger{finger}_joint_{j}'
                                     for finger in 'ABC' for j in (2, 3, 4))),
        abduction_joints=('gripper_fingerB_knuckle', 'gripper_fingerC_knuckle'),
        finger_names=('palm', 'finger A', 'finger B', 'finger C'),
        # Negative turns B (at +y) and C (at -y) toward each other: the gripper's scissor mode.
        scissor_joints=_closing(-1, 'gripper_fingerB_knuckle', 'gripper_fingerC_knuckle')),
    'allegro': HandSpec(
        name='allegro', class_id=3, display_name='Allegro', urdf='hands/allegro/allegro.urdf',
        base_link='base_link',
        finger_patterns=((r'^link_[0-3]\.0', 1), (r'^link_[4-7]\.0', 2), (r'^link_(8|9|10|11)\.0', 3),
                         (r'^link_1[2-5]\.0', 4)),
        palm_link='base_link', approach_axis=(1.0, 0.0, 0.0),
        # joint_12.0 turns the thumb toward the palm, joint_13.0 swings it across; both close positive.
        closing_signs=_closing(+1, *(f'joint_{j}.0' for j in (1, 2, 3, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15))),
        abduction_joints=('joint_0.0', 'joint_4.0', 'joint_8.0'),
        finger_names=('base', 'index', 'middle', 'ring', 'thumb')),
    'shadowhand': HandSpec(
        name='shadowhand', class_id=4, display_name='ShadowHand', urdf='hands/shadowhand/shadowhand.urdf',
        base_link='forearm',
        finger_patterns=((r'^ff', 1), (r'^mf', 2), (r'^rf', 3), (r'^lf', 4), (r'^th', 5)),
        # The palm, not the forearm that carries the wrist: the forearm's far end is not where objects go.
        palm_link='palm', approach_axis=(0.0, -1.0, 0.0),
        # THJ5 turns the opposed thumb under the palm, THJ4 opposes it (Shadow docs: positive), LFJ5 cups.
        closing_signs=_closing(+1, *(f'{finger}J{j}' for finger in ('FF', 'MF', 'RF', 'LF')
                                     for j in (1, 2, 3)),
                               'LFJ5', 'THJ5', 'THJ4', 'THJ3', 'THJ2', 'THJ1'),
        abduction_joints=('FFJ4', 'MFJ4', 'RFJ4', 'LFJ4', 'WRJ1', 'WRJ2'),
        finger_names=('palm', 'first', 'middle', 'ring', 'little', 'thumb')),
}

HAND_NAMES = tuple(sorted(HAND_SPECS, key=lambda name: HAND_SPECS[name].class_id))

_ALIASES = {'robotiq': 'robotiq_3finger', 'robotiq-3f': 'robotiq_3finger', 'robotiq_3f': 'robotiq_3finger',
            'shadow': 'shadowhand', 'shadow_hand': 'shadowhand', 'ez_gripper': 'ezgripper',
            'barrett_hand': 'barrett', 'barretthand': 'barrett'}


class UnknownHand(ValueError):
    """A hand name or class id that is none of the five hands."""


def hand_spec(name_or_class) -> HandSpec:
    """Return the HandSpec for a name (case-insensitive, a few aliases) or a class id 0-4."""
    if isinstance(name_or_class, int) and not isinstance(name_or_class, bool):
        for spec in HAND_SPECS.values():
            if spec.class_id == name_or_class:
                return spec
        raise UnknownHand(f'unknown hand class id {name_or_class}; expected 0-{len(HAND_SPECS) - 1}')
    key = str(name_or_class).strip().lower()
    key = _ALIASES.get(key, key)
    if key not in HAND_SPECS:
        raise UnknownHand(f'unknown hand {name_or_class!r}; expected one of {", ".join(HAND_NAMES)}')
    return HAND_SPECS[key]
