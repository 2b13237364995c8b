"""GraspSet: a batch of grasps of one hand on one object, as arrays, with a file format and ROS conversions.

File format (``.npz``, version 2): ``header``, UTF-8 JSON bytes with ``format_version``, ``hand``,
``object_name`` (may be empty), ``frame_id``, ``columns`` and ``metadata`` (a record of the tool that
wrote the file, e.g. a dataset shard's, ``read_metadata``), and ``values``, one float32 row per grasp
holding ``rotation`` (3, 3) and ``translation`` (3,) -- the hand base pose in the object frame, metres --
``theta`` (dof,) joint angles in ``HandModel.joint_names`` order (radians), then the per-grasp numeric
``extras`` (e.g. ``valid``, ``displacement_m`` (6,), ``penetration_m``). ``columns`` lists
``[name, shape of one grasp's entry, dtype]`` in row order; loading restores each dtype. float32 keeps a
pose to well under a micrometre and a microradian. Extras that float32 would not hold exactly (strings,
32/64-bit integers) are stored as their own arrays ``extra_<name>``.

Version 1 (still read): one array per field (``rotation``, ``translation``, ``theta`` float64, ``hand``,
``object_name``, ``frame_id``, ``format_version``) and ``extra_<name>`` for every extra. Every DexGrasp
tool reads and writes this format.
"""
from dataclasses import dataclass, field
import json
from pathlib import Path

import numpy as np

from .hand_specs import hand_spec

FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
# dtypes whose every value float32 holds exactly: these extras go into the packed float32 rows
_PACKABLE_KINDS = {'b', 'f'}
_PACKABLE_INTEGERS = {np.dtype(t) for t in (np.int8, np.uint8, np.int16, np.uint16)}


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

    def save(self, path, metadata: dict | None = None) -> Path:
        """Write the set as ``.npz`` (format 2 above) with an optional JSON-able ``metadata`` record."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fields = {'rotation': self.rotation, 'translation': self.translation, 'theta': self.theta}
        separate = {}
        for key, value in sorted(self.extras.items()):
            value = np.asarray(value)
            if _packable(value.dtype):
                fields[key] = value
            else:
                separate[f'extra_{key}'] = value
        columns = [[name, list(value.shape[1:]), value.dtype.str] for name, value in fields.items()]
        values = np.concatenate([value.reshape(len(self), int(np.prod(value.shape[1:], dtype=int)))
                                 for value in fields.values()], axis=1).astype(np.float32)
        header = {'format_version': FORMAT_VERSION, 'hand': self.hand, 'object_name': self.object_name,
                  'frame_id': self.frame_id, 'columns': columns, 'metadata': metadata or {}}
        # column-major: each column's bytes lie together, so constant flags and zeros compress to nothing
        np.savez_compressed(path, header=_text_bytes(json.dumps(header, sort_keys=True)),
                            values=np.asfortranarray(values), **separate)
        return path

    @classmethod
    def load(cls, path) -> 'GraspSet':
        """Read a set written by ``save`` (format 2) or by the format 1 writer."""
        with np.load(path, allow_pickle=False) as data:
            header = _header(path, data)
            separate = {key[len('extra_'):]: data[key] for key in data.files if key.startswith('extra_')}
            if header['format_version'] == 1:
                return cls(str(data['hand']), data['rotation'], data['translation'], data['theta'],
                           str(data['object_name']), str(data['frame_id']), separate)
            fields = _unpack(data['values'], header['columns']) | separate
            pose = [fields.pop(name) for name in ('rotation', 'translation', 'theta')]
            return cls(header['hand'], *pose, header['object_name'], header['frame_id'], fields)


def read_metadata(path) -> dict:
    """Return the ``metadata`` record of a GraspSet file without reading its grasps ({} for format 1)."""
    with np.load(path, allow_pickle=False) as data:
        return _header(path, data).get('metadata', {})


def _packable(dtype: np.dtype) -> bool:
    return dtype.kind in _PACKABLE_KINDS or dtype in _PACKABLE_INTEGERS


def _text_bytes(text: str) -> np.ndarray:
    return np.frombuffer(text.encode('utf-8'), dtype=np.uint8)


def _header(path, data) -> dict:
    """Return the header of an open file (format 1: its scalar fields); refuse unknown versions."""
    if 'header' in data.files:
        header = json.loads(bytes(data['header']).decode('utf-8'))
    else:
        header = {'format_version': int(data['format_version'])}
    if header['format_version'] not in READABLE_VERSIONS:
        raise ValueError(f'{path}: grasp file format {header["format_version"]}; this code reads '
                         f'{", ".join(map(str, READABLE_VERSIONS))}')
    return header


def _unpack(values: np.ndarray, columns: list) -> dict:
    """Split packed float32 rows (N, C) into the named arrays, each in its shape and dtype."""
    fields, start = {}, 0
    for name, shape, dtype in columns:
        width = int(np.prod(shape, dtype=int))
        fields[name] = values[:, start:start + width].reshape(len(values), *shape).astype(np.dtype(dtype))
        start += width
    if start != values.shape[1]:
        raise ValueError(f'grasp file columns cover {start} values per grasp, rows have {values.shape[1]}')
    return fields
