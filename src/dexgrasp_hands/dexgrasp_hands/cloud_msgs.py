"""PointCloud2 <-> numpy, with the checks every DexGrasp node makes on its input.

``sensor_msgs_py`` is not installable from PyPI, so the conversion lives here, once, for all nodes.
Reading accepts any PointCloud2 that has float32 or float64 ``x``, ``y``, ``z`` fields (extra fields,
padding and a ``point_step`` larger than the fields are fine); writing produces a dense, unorganized
cloud of float32 fields.
"""
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import PointField
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

_DATATYPES = {
    PointField.INT8: np.dtype('i1'), PointField.UINT8: np.dtype('u1'),
    PointField.INT16: np.dtype('i2'), PointField.UINT16: np.dtype('u2'),
    PointField.INT32: np.dtype('i4'), PointField.UINT32: np.dtype('u4'),
    PointField.FLOAT32: np.dtype('f4'), PointField.FLOAT64: np.dtype('f8'),
}


class CloudError(ValueError):
    """A point cloud that a node cannot use; the message says what is wrong."""


@dataclass
class CloudCheck:
    """Limits an input cloud must satisfy."""

    min_points: int = 64
    max_abs_coordinate_m: float = 100.0


def _structured_dtype(msg: PointCloud2) -> np.dtype:
    names, formats, offsets = [], [], []
    for field in msg.fields:
        if field.datatype not in _DATATYPES:
            raise CloudError(f'field {field.name!r} has unknown datatype {field.datatype}')
        base = _DATATYPES[field.datatype]
        if msg.is_bigendian:
            base = base.newbyteorder('>')
        names.append(field.name)
        formats.append(base if field.count <= 1 else (base, field.count))
        offsets.append(field.offset)
    return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                     'itemsize': msg.point_step})


def cloud_to_fields(msg: PointCloud2) -> dict:
    """Return every field of ``msg`` as a 1-D (or N x count) array, keyed by field name."""
    n_points = msg.width * msg.height
    if n_points == 0:
        return {field.name: np.zeros(0) for field in msg.fields}
    if msg.point_step == 0:
        raise CloudError('cloud has point_step 0')
    dtype = _structured_dtype(msg)
    expected = msg.row_step * msg.height if msg.row_step else msg.point_step * n_points
    data = bytes(msg.data)
    if len(data) < min(expected, msg.point_step * n_points):
        raise CloudError(f'cloud data has {len(data)} bytes; width*height*point_step needs '
                         f'{msg.point_step * n_points}')
    rows = []
    row_bytes = msg.row_step if msg.row_step else msg.point_step * msg.width
    for row in range(msg.height):
        start = row * row_bytes
        rows.append(np.frombuffer(data, dtype=dtype, count=msg.width, offset=start))
    structured = np.concatenate(rows) if len(rows) > 1 else rows[0]
    return {name: np.asarray(structured[name]) for name in dtype.names}


def cloud_to_xyz(msg: PointCloud2, check: CloudCheck | None = None) -> np.ndarray:
    """Return the (N, 3) float32 points of ``msg``; non-finite points are an error, not dropped.

    Raises CloudError naming the problem: missing x/y/z fields, too few points, NaN or inf
    coordinates, coordinates too far away to be an object in front of a robot.
    """
    check = check or CloudCheck()
    names = [field.name for field in msg.fields]
    missing = [axis for axis in ('x', 'y', 'z') if axis not in names]
    if missing:
        raise CloudError(f'cloud lacks field(s) {missing}; has {names or "no fields"}')
    fields = cloud_to_fields(msg)
    points = np.stack([fields['x'], fields['y'], fields['z']], axis=-1).astype(np.float32)
    if len(points) < check.min_points:
        raise CloudError(f'cloud has {len(points)} points; need at least {check.min_points}')
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        raise CloudError(f'cloud has {int((~finite).sum())} of {len(points)} points with NaN or '
                         'inf coordinates; filter them (e.g. a passthrough filter) before sending')
    far = float(np.abs(points).max())
    if far > check.max_abs_coordinate_m:
        raise CloudError(f'cloud has a coordinate of {far:.1f} m; expected an object within '
                         f'{check.max_abs_coordinate_m} m of the frame origin')
    return points


def xyz_to_cloud(points: np.ndarray, header: Header | None = None,
                 extra_fields: dict | None = None) -> PointCloud2:
    """Pack (N, 3) points and optional per-point float fields into a dense float32 PointCloud2."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    columns = {'x': points[:, 0], 'y': points[:, 1], 'z': points[:, 2]}
    for name, values in (extra_fields or {}).items():
        values = np.asarray(values, dtype=np.float32).reshape(-1)
        if len(values) != len(points):
            raise CloudError(f'field {name!r} has {len(values)} values for {len(points)} points')
        columns[name] = values
    msg = PointCloud2()
    if header is not None:
        msg.header = header
    msg.height = 1
    msg.width = len(points)
    msg.fields = [PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, name in enumerate(columns)]
    msg.is_bigendian = False
    msg.point_step = 4 * len(columns)
    msg.row_step = msg.point_step * msg.width
    msg.is_dense = True
    msg.data = np.stack(list(columns.values()), axis=-1).astype('<f4').tobytes()
    return msg
