"""Typed settings of the grasp synthesis; every number that changes a result lives here.

Defaults follow DexGraspNet's annealing (Wang et al. 2023, after DFC, Liu et al. 2021): energy weights
w_dis = w_pen = 100, w_spen = 10, w_joints = 1; RMSProp steps of 0.005 decayed by 0.95 every 50 steps;
Metropolis acceptance at temperature 18 decayed by 0.95 every 30 steps; each contact index is resampled
with probability 0.5 per step. DexGraspNet runs 6000 steps of 0.005 on a GPU; the CPU default here
is 500 steps of 0.01.
"""
from dataclasses import asdict, dataclass, field, replace
import hashlib
import json

from dexgrasp_hands.hand_specs import GRASP_MODES


@dataclass(frozen=True)
class EnergyWeights:
    """Weights of the energy terms (force closure has weight 1)."""

    fc: float = 1.0
    distance: float = 100.0          # contacts to the object surface (sum of |d|, metres)
    object_in_hand: float = 100.0    # object points inside the hand (sum of depths, metres)
    hand_in_object: float = 100.0    # hand points inside the object (sum of depths, metres)
    self_penetration: float = 10.0   # points of different fingers closer than the margin
    joint_limits: float = 1.0        # radians beyond the URDF limits


@dataclass(frozen=True)
class InitSettings:
    """Where the optimization starts: the open hand in front of the object's convex hull."""

    distance_lower_m: float = 0.01   # grasp point (pad centroid) this far outside the hull...
    distance_upper_m: float = 0.04   # ...up to this far
    cone_angle_rad: float = 0.5236   # approach axis jittered within this cone about the inward normal
    theta_jitter: float = 0.1        # flexion joints: pre-grasp + this fraction of their range, at random
    spread_fraction: float = 0.5     # abduction joints: uniform in this central fraction of their range


# A scissor grasp (HandSpec's grasp modes) starts with the object already between the open fingers: the
# centroid of the flanks 1 to 3 cm inside the hull, i.e. near the middle of the small objects it is for.
SCISSOR_INIT = InitSettings(distance_lower_m=-0.03, distance_upper_m=-0.01)


@dataclass(frozen=True)
class AnnealSettings:
    """Annealed RMSProp with Metropolis acceptance and contact resampling (DexGraspNet's schedule)."""

    n_steps: int = 500
    step_size: float = 0.01
    step_size_period: int = 50
    starting_temperature: float = 18.0
    temperature_decay: float = 0.95
    annealing_period: int = 30
    rmsprop_mu: float = 0.98
    switch_probability: float = 0.5


# How ``n_hand_points`` of the hand's surface cloud are picked for the hand-into-object term:
# 'even': evenly spaced over the whole cloud, so every link has its share;
# 'leading': every k-th point with k = n_surface // n_hand_points, cut to the first n_hand_points. When the
# cloud has fewer than 2 n_hand_points (Barrett, Robotiq-3F: 1023 of 1024) k is 1 and the last links are
# never tested: 5 Barrett and 10 Robotiq-3F finger links could sink into the object unpenalized. Configs
# written before this setting existed mean 'leading' (``from_dict``), so their shards can be reproduced.
HAND_POINT_SUBSETS = ('even', 'leading')
LEGACY_HAND_POINT_SUBSET = 'leading'   # what a config without the setting means

# The palm-clearance term keeps the palm's hand points (finger label 0, among the ``hand_point_subset``)
# at least ``palm_clearance_m`` outside the object, weighted as ``hand_in_object``. Why: on the starved
# pairs (EZGripper on the hammer and the cracker box, ShadowHand on the cracker box) the optimized palm
# leans on the object with 10-25 N after settling while each fingertip pushes 0.4-9.4 N, and the object
# is shoved out (``scripts/contact_model_trial.py --forces``). At 1 cm the palm comes off the object, but
# the pairs still keep 2 of 144 candidates (dataset README): one or two fingers alone press then. So the
# term stays off by default; 0 is also what every config written before the setting means (``to_dict``
# leaves it out then, so their tags stay).
LEGACY_PALM_CLEARANCE_M = 0.0

# The straddle filter keeps a starting pose (flexion mode) only when the open hand, pushed along its
# approach axis until its grasp point is ``init_straddle_depth_m`` past the hull point it aims at, has at most
# ``STRADDLE_MAX_INSIDE`` of its pad points inside the object: the object fits between the open fingers, so
# closing them clamps it. Why: on a large box most starts face a side wider than the hand's opening, and the
# optimizer then settles the pads on one face (contacts near the surface, unit normals that balance) where
# closing joints press with one or two fingers only. At 3 cm on the cracker box it kept 5.0 % of EZGripper's
# candidates (0.4 % before) and 2.9 % of ShadowHand's (1.4 %; dataset README). ``init_straddle_oversample``
# starts are drawn per kept one; when too few pass, the least-inside rest fill the batch. 0 m: off, the old
# starts (every config written before the setting existed).
LEGACY_STRADDLE_DEPTH_M = 0.0
DEFAULT_STRADDLE_OVERSAMPLE = 8
STRADDLE_MAX_INSIDE = 0.1

# Settings added after configs were first written, with what a config that lacks one means: ``to_dict``
# leaves a setting out at that value, so the tags of the older configs stay, and ``from_dict`` puts it back.
LEGACY_SETTINGS = {'hand_point_subset': LEGACY_HAND_POINT_SUBSET, 'palm_clearance_m': LEGACY_PALM_CLEARANCE_M,
                   'init_straddle_depth_m': LEGACY_STRADDLE_DEPTH_M,
                   'init_straddle_oversample': DEFAULT_STRADDLE_OVERSAMPLE}


@dataclass(frozen=True)
class SynthesisConfig:
    """Everything a synthesis run depends on, besides the hand, the object and the seed."""

    grasp_mode: str = 'flexion'       # which joints close the grasp, which surfaces touch (GRASP_MODES)
    batch_size: int = 64
    n_contacts: int = 4
    n_hand_points: int = 512          # hand surface points (hand-into-object penetration)
    hand_point_subset: str = 'even'   # how they are picked: HAND_POINT_SUBSETS
    palm_clearance_m: float = LEGACY_PALM_CLEARANCE_M   # palm points kept this far outside (0: off)
    init_straddle_depth_m: float = LEGACY_STRADDLE_DEPTH_M  # starts whose open fingers straddle the object
    init_straddle_oversample: int = DEFAULT_STRADDLE_OVERSAMPLE   # starts drawn per kept one by it
    n_object_points: int = 2048       # object cloud (contact distance, normals)
    n_object_penetration_points: int = 128  # subset tested against the hand SDF
    self_penetration_margin_m: float = 0.005
    self_penetration_points_per_link: int = 12
    object_sdf_grid: int = 48
    weights: EnergyWeights = field(default_factory=EnergyWeights)
    init: InitSettings = field(default_factory=InitSettings)
    anneal: AnnealSettings = field(default_factory=AnnealSettings)
    # candidate filter before physics: contacts within this of the surface, penetration below this
    max_contact_distance_m: float = 0.01
    max_penetration_m: float = 0.005

    def __post_init__(self):
        """Refuse a grasp mode no hand has and an unknown hand point subset."""
        if self.grasp_mode not in GRASP_MODES:
            raise ValueError(f'unknown grasp mode {self.grasp_mode!r}; the modes are {list(GRASP_MODES)}')
        if self.hand_point_subset not in HAND_POINT_SUBSETS:
            raise ValueError(f'unknown hand point subset {self.hand_point_subset!r}; '
                             f'the subsets are {list(HAND_POINT_SUBSETS)}')
        if not 0.0 <= self.palm_clearance_m < 0.05:
            raise ValueError(f'palm clearance {self.palm_clearance_m} m: give 0 (off) up to 5 cm')
        if not 0.0 <= self.init_straddle_depth_m < 0.05:
            raise ValueError(f'straddle depth {self.init_straddle_depth_m} m: give 0 (off) up to 5 cm')
        if self.init_straddle_depth_m > 0.0 and self.grasp_mode != 'flexion':
            raise ValueError(f'the straddle filter is for flexion starts; {self.grasp_mode} starts begin '
                             f'with the object between the fingers already')
        if self.init_straddle_oversample < 1:
            raise ValueError(f'straddle oversample {self.init_straddle_oversample}: give at least 1')

    @classmethod
    def for_mode(cls, grasp_mode: str = 'flexion', **settings) -> 'SynthesisConfig':
        """Return the settings of a grasp mode: a scissor grasp starts with the object between the fingers."""
        settings.setdefault('init', SCISSOR_INIT if grasp_mode == 'scissor' else InitSettings())
        return cls(grasp_mode=grasp_mode, **settings)

    def to_dict(self) -> dict:
        """Return the settings as plain JSON-able data, leaving out legacy values (old configs lack them)."""
        data = asdict(self)
        return {key: value for key, value in data.items()
                if key not in LEGACY_SETTINGS or value != LEGACY_SETTINGS[key]}

    @classmethod
    def from_dict(cls, data: dict) -> 'SynthesisConfig':
        """Rebuild settings written by ``to_dict``."""
        data = {**LEGACY_SETTINGS, **data}
        nested = {'weights': EnergyWeights, 'init': InitSettings, 'anneal': AnnealSettings}
        for key, kind in nested.items():
            if key in data:
                data[key] = kind(**data[key])
        return cls(**data)

    def tag(self) -> str:
        """Return a short hash of the settings, stored with every shard."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def with_steps(self, n_steps: int) -> 'SynthesisConfig':
        """Return a copy with another number of annealing steps."""
        return replace(self, anneal=replace(self.anneal, n_steps=n_steps))
