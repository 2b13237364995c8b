"""One MuJoCo model per (hand, object), built with MjSpec, compiled once and reused for every grasp.

The mended hand from dexgrasp_hands, a position actuator on every joint, and the object as a free body
made of its convex pieces.
"""
from dataclasses import dataclass

import mujoco
import numpy as np

from dexgrasp_hands.hand_specs import hand_spec, VIRTUAL_JOINTS
from dexgrasp_hands.mujoco_hand import hand_mjspec

from .pieces import ConvexPieces
from .params import hand_gains, PhysicsParams

OBJECT_BODY = 'object'
# While the fingers close, contacts resolve small penetrations by pushing, and without gravity a free object
# pushed that way drifts off for good. So during settling the object's free joint is heavily damped (the
# implicit integrator takes any damping): it creeps at force / damping, under 1 mm for a 5 N push over 0.5 s.
# A weld equality would do it too, but MuJoCo's soft equalities let a 0.1 kg object give by 2 cm per newton.
HOLD_DAMPING_LINEAR = 1e4             # N s/m
HOLD_DAMPING_ANGULAR = 1e2            # N m s/rad
HAND_CONTYPE, OBJECT_CONTYPE = 1, 2   # hand geoms touch hand and object; object geoms touch the hand only
_INTEGRATORS = {'euler': mujoco.mjtIntegrator.mjINT_EULER, 'implicit': mujoco.mjtIntegrator.mjINT_IMPLICIT,
                'implicitfast': mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                'rk4': mujoco.mjtIntegrator.mjINT_RK4}
_CONES = {'pyramidal': mujoco.mjtCone.mjCONE_PYRAMIDAL, 'elliptic': mujoco.mjtCone.mjCONE_ELLIPTIC}


def _set_options(spec: mujoco.MjSpec, params: PhysicsParams) -> None:
    solver = params.solver
    spec.option.gravity = [0.0, 0.0, 0.0]     # the paper's protocol: only the test acceleration acts
    spec.option.timestep = params.timestep_s
    spec.option.integrator = _INTEGRATORS[solver.integrator]
    spec.option.cone = _CONES[solver.cone]
    spec.option.impratio = solver.impratio
    spec.option.iterations = solver.iterations
    spec.option.tolerance = solver.tolerance
    spec.option.noslip_iterations = solver.noslip_iterations


def _add_actuators(spec: mujoco.MjSpec, hand: str) -> None:
    """Add a position actuator per joint, virtual base joints included, with the hand's gains."""
    gains = hand_gains(hand)
    for joint in spec.joints:
        if joint.name in VIRTUAL_JOINTS[:3]:
            kp, armature = gains.translation_kp, gains.translation_armature
        elif joint.name in VIRTUAL_JOINTS[3:]:
            kp, armature = gains.rotation_kp, gains.rotation_armature
        else:
            kp, armature = gains.finger_kp, gains.finger_armature
        joint.armature = armature
        actuator = spec.add_actuator(name=f'hold_{joint.name}', target=joint.name,
                                     trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=kp, dampratio=gains.damping_ratio)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE   # the target may be any reachable pose


def _geom_bodies(spec: mujoco.MjSpec) -> list:
    return [body for body in spec.bodies if body.name != 'world' and len(body.geoms) > 0]


def _geom_ancestors(body, with_geoms: set, count: int) -> list:
    """Return the ``count`` nearest ancestors of ``body`` that carry geometry."""
    ancestors, parent = [], body.parent
    while parent is not None and parent.name != 'world' and len(ancestors) < count:
        if parent.name in with_geoms:
            ancestors.append(parent.name)
        parent = parent.parent
    return ancestors


def _touching_at_rest(spec: mujoco.MjSpec) -> set:
    """Body pairs of the hand whose collision meshes overlap in the zero (open) configuration."""
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pairs = set()
    for contact in data.contact[:data.ncon]:
        names = sorted((model.body(model.geom_bodyid[contact.geom1]).name,
                        model.body(model.geom_bodyid[contact.geom2]).name))
        pairs.add(tuple(names))
    return pairs


def _exclude_adjacent_links(spec: mujoco.MjSpec) -> list:
    """Exclude self-contacts between neighbouring links; return the excluded body pairs.

    Excluded: a link and its two nearest ancestors with geometry (the joint between a finger's base and
    its proximal link sits inside the palm's mesh on the Robotiq-3F, and MuJoCo's ``filterparent`` only
    skips direct parents), and any pair whose meshes already overlap in the open zero configuration (a
    modelling artefact such as Allegro's thumb base inside its palm). Other links still collide: a finger
    may not pass through another. The paper dropped the Robotiq-3F for exactly these self-collisions.
    """
    bodies = _geom_bodies(spec)
    with_geoms = {body.name for body in bodies}
    pairs = set()
    for body in bodies:
        for ancestor in _geom_ancestors(body, with_geoms, 2):
            pairs.add(tuple(sorted((ancestor, body.name))))
    pairs |= _touching_at_rest(spec)
    for first, second in sorted(pairs):
        spec.add_exclude(bodyname1=first, bodyname2=second)
    return sorted(pairs)


def _friction(params: PhysicsParams) -> list:
    return [params.object.sliding_friction, params.object.torsional_friction, params.object.rolling_friction]


def _set_hand_contacts(spec: mujoco.MjSpec, params: PhysicsParams) -> None:
    friction = _friction(params)
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = HAND_CONTYPE, HAND_CONTYPE
        geom.friction = friction


def _add_object(spec: mujoco.MjSpec, pieces: ConvexPieces, params: PhysicsParams) -> None:
    body = spec.worldbody.add_body(name=OBJECT_BODY)
    body.add_freejoint(name='object_free')
    friction = _friction(params)
    for i, (vertices, faces) in enumerate(zip(pieces.vertices, pieces.faces)):
        mesh_name = f'object_piece_{i}'
        spec.add_mesh(name=mesh_name, uservert=np.asarray(vertices, dtype=np.float64).ravel().tolist(),
                      userface=np.asarray(faces, dtype=np.int32).ravel().tolist())
        body.add_geom(name=mesh_name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name,
                      density=params.object.density_kg_m3, friction=friction,
                      contype=OBJECT_CONTYPE, conaffinity=HAND_CONTYPE)


def build_grasp_spec(hand, pieces: ConvexPieces, params: PhysicsParams) -> mujoco.MjSpec:
    """Return the MjSpec of one hand holding one object (not compiled)."""
    name = hand_spec(hand).name
    spec = hand_mjspec(name)
    spec.modelname = f'{name}_{pieces.mesh_hash}'
    _set_options(spec, params)
    _set_hand_contacts(spec, params)
    _exclude_adjacent_links(spec)
    _add_actuators(spec, name)
    _add_object(spec, pieces, params)
    return spec


@dataclass
class GraspScene:
    """A compiled (hand, object) model with the index maps from HandModel's config order to MuJoCo's."""

    model: mujoco.MjModel
    data: mujoco.MjData
    hand_qpos_adr: np.ndarray      # (6 + dof,) qpos address of each config entry
    hand_actuator: np.ndarray      # (6 + dof,) actuator id of each config entry
    object_body: int
    object_qpos_adr: int
    object_mass_kg: float
    object_dof_adr: int

    @classmethod
    def build(cls, hand, joint_names, pieces: ConvexPieces, params: PhysicsParams) -> 'GraspScene':
        """Compile the model of ``hand`` (``joint_names`` in HandModel order) holding ``pieces``."""
        model = build_grasp_spec(hand, pieces, params).compile()
        names = list(VIRTUAL_JOINTS) + list(joint_names)
        qpos_adr = np.array([model.jnt_qposadr[model.joint(n).id] for n in names])
        actuators = np.array([model.actuator(f'hold_{n}').id for n in names])
        body = model.body(OBJECT_BODY).id
        object_joint = model.body_jntadr[body]
        return cls(model, mujoco.MjData(model), qpos_adr, actuators, body,
                   int(model.jnt_qposadr[object_joint]),
                   float(model.body_subtreemass[body]), int(model.jnt_dofadr[object_joint]))

    def reset(self, config: np.ndarray, target_config: np.ndarray) -> None:
        """Put the hand at ``config``, the object at rest at its origin, the controller at ``target``."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.hand_qpos_adr] = config
        self.data.qpos[self.object_qpos_adr:self.object_qpos_adr + 7] = [0, 0, 0, 1, 0, 0, 0]
        self.data.ctrl[self.hand_actuator] = target_config
        self.hold_object(True)
        mujoco.mj_forward(self.model, self.data)

    def hold_object(self, held: bool) -> None:
        """Pin the object in place (settling) or let it move freely (the test)."""
        dofs = slice(self.object_dof_adr, self.object_dof_adr + 6)
        self.model.dof_damping[dofs] = [HOLD_DAMPING_LINEAR] * 3 + [HOLD_DAMPING_ANGULAR] * 3 if held else 0.0

    def object_position(self) -> np.ndarray:
        """Position of the object's centre of mass in the world (= object at rest) frame."""
        return self.data.xipos[self.object_body].copy()

    def object_velocity(self) -> np.ndarray:
        """Linear velocity of the object's centre of mass (world frame)."""
        dof = self.data.qvel[self.object_dof_adr:self.object_dof_adr + 6]
        angular_world = self.data.xmat[self.object_body].reshape(3, 3) @ dof[3:]   # free joint: local
        lever = self.data.xipos[self.object_body] - self.data.xpos[self.object_body]
        return dof[:3] + np.cross(angular_world, lever)

    def object_in_contact(self) -> bool:
        """Whether any active contact involves the object."""
        ncon = self.data.ncon
        if ncon == 0:
            return False
        bodies = self.model.geom_bodyid[self.data.contact.geom[:ncon]]
        return bool((bodies == self.object_body).any())

    def hand_config(self) -> np.ndarray:
        """Return the hand configuration in HandModel order."""
        return self.data.qpos[self.hand_qpos_adr].copy()
