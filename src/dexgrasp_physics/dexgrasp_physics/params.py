"""Named parameters of the Physics Discriminator, with their documented defaults.

Everything that changes a verdict lives here, so that a verdict can be reproduced from its parameters
(``PhysicsParams.protocol_tag`` is stored with every result). See the package README for why each default
was chosen.
"""
from dataclasses import asdict, dataclass, field, replace

from dexgrasp_hands.hand_specs import hand_spec

# Uniform acceleration applied to the object in each of the six test directions (m/s^2).
PROTOCOL_ACCELERATION = {
    'paper': 0.5,     # the paper (Isaac Gym, after GenDexGrasp)
    'strict': 9.81,   # DexGraspNet / BODex: the grasp must hold against gravity in any direction
}
TEST_DIRECTIONS = ('+x', '-x', '+y', '-y', '+z', '-z')
DIRECTION_VECTORS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


class ParameterError(ValueError):
    """A parameter value the discriminator cannot run with; the message says which and why."""


@dataclass(frozen=True)
class HandGains:
    """Position-actuator gains holding one hand (gravity is off, so these only fight contact forces).

    ``translation_kp`` (N/m) acts on move_x/y/z, ``rotation_kp`` (N m/rad) on rot_r/p/y, ``finger_kp``
    (N m/rad) on the hand's own joints. Damping is set by ``damping_ratio`` (1 = critical, MuJoCo's
    ``dampratio``), so it follows each joint's reflected inertia. ``*_armature`` adds rotor inertia: the
    URDF finger links weigh grams and have inertias near MuJoCo's 1e-7 floor, and without armature a useful
    finger stiffness would need a timestep of microseconds.
    """

    translation_kp: float = 5000.0
    rotation_kp: float = 500.0
    finger_kp: float = 5.0
    translation_armature: float = 0.5
    rotation_armature: float = 0.01
    finger_armature: float = 0.002
    damping_ratio: float = 1.0


# Per hand: the finger stiffness scales with the hand's size and the torque its motors give (Allegro and
# ShadowHand fingers are small and weak, the Robotiq-3F's are large and strong).
HAND_GAINS = {
    'ezgripper': HandGains(finger_kp=5.0),
    'barrett': HandGains(finger_kp=10.0),
    'robotiq_3finger': HandGains(translation_kp=10000.0, rotation_kp=1000.0, finger_kp=10.0,
                                 translation_armature=1.0, rotation_armature=0.05),
    'allegro': HandGains(finger_kp=3.0),
    'shadowhand': HandGains(finger_kp=3.0),
}


def hand_gains(hand) -> HandGains:
    """Return the documented gains of a hand (name or class id)."""
    return HAND_GAINS[hand_spec(hand).name]


@dataclass(frozen=True)
class ObjectPhysics:
    """How the object is simulated: a free body of uniform density with MuJoCo's contact friction."""

    density_kg_m3: float = 500.0          # a plastic / wooden household object; mass follows its volume
    sliding_friction: float = 1.0         # MuJoCo's default; Isaac Gym's default is 1.0 as well
    # MuJoCo reads these two only for contacts with condim 4 / 6; the scene keeps the default condim 3
    # (sliding only). A condim 4/6 trial on the starved pairs: scripts/contact_model_trial.py.
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001


@dataclass(frozen=True)
class SolverSettings:
    """MuJoCo options used for every grasp."""

    # Physics steps per control step: timestep = 1/60 s / 2 = 8.33 ms. A held grasp costs 6 x 60 x substeps
    # steps, so this is the discriminator's speed; 2 agrees with 8 on 98 % of 300 verdicts (README).
    substeps: int = 2
    integrator: str = 'implicitfast'      # implicit in the actuator damping: stable with stiff position gains
    cone: str = 'elliptic'                # elliptic friction cones do not let a held object creep sideways
    impratio: float = 10.0                # stiffer friction than normal force: less slip of a held object
    iterations: int = 50
    tolerance: float = 1e-8
    noslip_iterations: int = 0


@dataclass(frozen=True)
class RefinementSettings:
    """Contact-aware refinement (paper Sec. 3.3)."""

    enabled: bool = True
    contact_distance_m: float = 0.005     # hand points within 5 mm of the object take part (the paper)
    press_depth_m: float = 0.003          # the goal lies this far beyond the surface, so the fingers squeeze
    max_translation_step_m: float = 0.005  # bounds of the single gradient step: the 5 mm band
    max_joint_step_rad: float = 0.3


@dataclass(frozen=True)
class PhysicsParams:
    """All settings of one validation run."""

    protocol: str = 'paper'
    threshold_m: float = 0.02             # fails if the object moves more than this in any direction
    control_rate_hz: float = 60.0         # the paper: 1 s = 60 control steps
    test_duration_s: float = 1.0
    settle_steps: int = 20                # control steps (1/3 s) of closing onto the held object
    acceleration_scale: float = 1.0       # times the protocol's acceleration (the cross-check doubles it)
    object: ObjectPhysics = field(default_factory=ObjectPhysics)
    solver: SolverSettings = field(default_factory=SolverSettings)
    refinement: RefinementSettings = field(default_factory=RefinementSettings)

    def __post_init__(self):
        """Refuse values the discriminator cannot run with."""
        check_params(self)

    @property
    def acceleration_m_s2(self) -> float:
        """The test acceleration of the protocol (m/s^2)."""
        return PROTOCOL_ACCELERATION[self.protocol] * self.acceleration_scale

    @property
    def timestep_s(self) -> float:
        """Physics timestep of MuJoCo (s)."""
        return 1.0 / self.control_rate_hz / self.solver.substeps

    @property
    def test_steps(self) -> int:
        """Control steps of one direction's test (60 for the paper's 1 s)."""
        return int(round(self.test_duration_s * self.control_rate_hz))

    @property
    def protocol_tag(self) -> str:
        """Short description stored with every verdict, e.g. ``paper:0.5m/s2,2cm,dt=2.08ms,refined``."""
        refined = 'refined' if self.refinement.enabled else 'unrefined'
        return (f'{self.protocol}:{self.acceleration_m_s2:g}m/s2,{self.threshold_m * 100:g}cm,'
                f'dt={self.timestep_s * 1000:.3g}ms,{refined}')

    def model_key(self) -> tuple:
        """Return the settings that go into a compiled model (the rest is applied at run time)."""
        return (self.control_rate_hz, tuple(asdict(self.object).values()),
                tuple(asdict(self.solver).values()))

    def with_changes(self, **changes) -> 'PhysicsParams':
        """Return a copy with top-level fields or ``solver__x``, ``refinement__x``, ``object__x`` changed."""
        nested = {}
        for key in [k for k in changes if '__' in k]:
            group, name = key.split('__', 1)
            nested.setdefault(group, {})[name] = changes.pop(key)
        for group, values in nested.items():
            changes[group] = replace(getattr(self, group), **values)
        return replace(self, **changes)


def check_params(params: PhysicsParams) -> None:
    """Raise ParameterError naming the first unusable value."""
    if params.protocol not in PROTOCOL_ACCELERATION:
        raise ParameterError(f'protocol {params.protocol!r}; expected one of {sorted(PROTOCOL_ACCELERATION)}')
    if not 0.0 < params.threshold_m < 1.0:
        raise ParameterError(f'threshold {params.threshold_m} m; expected between 0 and 1 m (paper: 0.02)')
    if params.solver.substeps < 1 or params.settle_steps < 0 or params.test_duration_s <= 0:
        raise ParameterError('substeps must be >= 1, settle_steps >= 0 and test_duration_s > 0')
    if params.solver.integrator not in ('euler', 'implicit', 'implicitfast', 'rk4'):
        raise ParameterError(f'integrator {params.solver.integrator!r}; expected euler, implicit, '
                             'implicitfast or rk4')
    if params.solver.cone not in ('pyramidal', 'elliptic'):
        raise ParameterError(f'cone {params.solver.cone!r}; expected pyramidal or elliptic')
    if params.object.density_kg_m3 <= 0 or params.object.sliding_friction <= 0:
        raise ParameterError('object density and friction must be positive')
    if params.refinement.contact_distance_m < 0 or params.refinement.press_depth_m < 0:
        raise ParameterError('refinement distances must be >= 0')
