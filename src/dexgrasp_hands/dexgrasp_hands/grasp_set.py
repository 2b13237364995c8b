"""GraspSet: a batch of grasps of one hand on one object, as arrays, with a file format and ROS conversions.

File format (``.npz``, version 1): ``format_version`` (int), ``hand`` (str), ``object_name`` (str, may be
empty), ``frame_id`` (str), ``rotation`` (N, 3, 3), ``translation`` (N, 3) -- the hand base pose in the
object frame, metres -- ``theta`` (N, dof) joint angles in ``HandModel.joint_names`` order (radians), and
optional per-grasp arrays in ``extras`` saved as ``extra_<name>`` (e.g. ``extra_valid``,
``extra_displacement_m`` (N, 6), ``extra_penetration_m``). Every DexGrasp tool reads and writes this format.
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .hand_specs import hand_spec

FORMAT_VERSION = 1


@dataclass
class GraspSet:
    """N grasps of one hand: base rotation (N, 3, 3), translation (N, 3), joint angles (N, dof)."""

    hand: str
    rotation: np.ndarray
    translation: np.ndarray
    theta: np.ndarray
    object_name: str = ''
    frame_id: str = ''
    extras: dict = field(default_factory=dict)

    def __post_init__(self):
        """Normalize the hand name and check shapes and values."""
        self.hand = hand_spec(self.hand).name
        self.rotation = np.asarray(self.rotation, dtype=np.float64).reshape(-1, 3, 3)
        self.translation = np.asarray(self.translation, dtype=np.float64).reshape(-1, 3)
        self.theta = np.asarray(self.theta, dtype=np.float64)
        if self.theta.ndim == 1:
            self.theta = self.theta.reshape(len(self.translation), -1)
        n = len(self.rotation)
        if len(self.translation) != n or len(self.theta) != n:
            raise ValueError(f'grasp set has {n} rotations, {len(self.translation)} translations and '
                             f'{len(self.theta)} joint vectors; they must match')
        for name in ('rotation', 'translation', 'theta'):
            if not np.isfinite(getattr(self, name)).all():
                raise ValueError(f'grasp set {name} has NaN or inf values')

    def __len__(self) -> int:
        """Return the number of grasps."""
        return len(self.rotation)

    def subset(self, index) -> 'GraspSet':
        """Return the grasps at ``index`` (array of ints or booleans)."""
        index = np.asarray(index)
        extras = {key: np.asarray(value)[index] for key, value in self.extras.items()}
        return GraspSet(self.hand, self.rotation[index], self.translation[index], self.theta[index],
                        self.object_name, self.frame_id, extras)

    @classmethod
    def concatenate(cls, sets: list) -> 'GraspSet':
        """Join sets of one hand and object (the first set's frame; extras every set has)."""
        first = sets[0]
        if any(s.hand != first.hand or s.object_name != first.object_name for s in sets):
            raise ValueError('can only join grasp sets of one hand and object, got '
                             f'{sorted({(s.hand, s.object_name) for s in sets})}')
        shared = set(first.extras).intersection(*(s.extras for s in sets))
        extras = {key: np.concatenate([np.asarray(s.extras[key]) for s in sets]) for key in sorted(shared)}
        return cls(first.hand, np.concatenate([s.rotation for s in sets]),
                   np.concatenate([s.translation for s in sets]), np.concatenate([s.theta for s in sets]),
                   first.object_name, first.frame_id, extras)

    def save(self, path) -> Path:
        """Write the set as ``.npz`` (format above)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f'extra_{key}': np.asarray(value) for key, value in self.extras.items()}
        np.savez_compressed(path, format_version=FORMAT_VERSION, hand=self.hand, object_name=self.object_name,
                            frame_id=self.frame_id, rotation=self.rotation, translation=self.translation,
                            theta=self.theta, **arrays)
        return path

    @classmethod
    def load(cls, path) -> 'GraspSet':
        """Read a set written by ``save``."""
        with np.load(path, allow_pickle=False) as data:
            version = int(data['format_version'])
            if version != FORMAT_VERSION:
                raise ValueError(f'{path}: grasp file format {version}; this code reads {FORMAT_VERSION}')
            extras = {key[len('extra_'):]: data[key] for key in data.files if key.startswith('extra_')}
            return cls(str(data['hand']), data['rotation'], data['translation'], data['theta'],
                       str(data['object_name']), str(data['frame_id']), extras)
