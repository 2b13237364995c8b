"""A MuJoCo model of a hand, loaded from its URDF with MjSpec and mended in code.

The URDFs stay as shipped; what MuJoCo needs is fixed here:

* the virtual base links carry no mass or inertia -> ``compiler.boundmass`` / ``boundinertia``;
* ShadowHand's ``ffknuckle`` inertia is not positive definite -> ``compiler.balanceinertia``;
* EZGripper's ``base_link`` carries a 0.42 m cylinder (the stand of the standalone gripper) -> removed;
* MuJoCo strips mesh paths and fuses static bodies by default -> ``strippath="false"``, ``fusestatic="false"``
  so every URDF link stays a body (the kinematics tests compare them one by one);
* MuJoCo turns ``<mimic>`` tags into joint equalities; MultiDex (and HandModel) treat every joint as free,
  so the equalities are removed and a grasp's joint angles mean the same thing in both.
"""
import re

import mujoco

from .assets import asset_path
from .hand_specs import hand_spec

MIN_BODY_MASS_KG = 1e-3
MIN_BODY_INERTIA = 1e-7


def _mujoco_urdf_text(urdf_path) -> str:
    text = urdf_path.read_text()
    compiler = (f'<mujoco><compiler meshdir="{urdf_path.parent}" strippath="false" fusestatic="false" '
                'discardvisual="true" balanceinertia="true"/></mujoco>')
    return re.sub(r'(<robot[^>]*>)', r'\1' + compiler, text, count=1)


def hand_mjspec(hand) -> mujoco.MjSpec:
    """Return an MjSpec of the hand (virtual joints included), ready to compile or to attach."""
    spec_of_hand = hand_spec(hand)
    urdf_path = asset_path(spec_of_hand.urdf)
    spec = mujoco.MjSpec.from_string(_mujoco_urdf_text(urdf_path))
    spec.compiler.boundmass = MIN_BODY_MASS_KG
    spec.compiler.boundinertia = MIN_BODY_INERTIA
    spec.compiler.balanceinertia = True
    for equality in list(spec.equalities):
        spec.delete(equality)
    for link in spec_of_hand.ignored_collision_links:
        body = spec.body(link)
        if body is not None:
            for geom in list(body.geoms):
                spec.delete(geom)
    return spec


def compile_hand(hand) -> mujoco.MjModel:
    """Compile the mended hand model."""
    return hand_mjspec(hand).compile()
