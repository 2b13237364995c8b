"""PointCloud2 <-> numpy, with the one input check every DexGrasp node makes on an object cloud.

``sensor_msgs_py`` is not installable from PyPI, so the conversion lives here, once, for all nodes.

Reading (``cloud_to_fields``, ``cloud_to_xyz``) accepts any well-formed PointCloud2: float32 or float64
``x``, ``y``, ``z`` fields with ``count`` 1, extra fields, padding, a ``point_step`` larger than the fields,
``row_step`` padding, big-endian data. It refuses, with a CloudError that says what was expected and what
came, every layout that does not add up: unknown datatypes, a field past the end of ``point_step`` or
overlapping another, duplicate field names, ``row_step`` shorter than a row, ``data`` whose length is not
``row_step * height``, more than ``CloudCheck.max_message_points`` points.

``cloud_to_xyz`` then checks the object (``CloudCheck``, the one place for these limits):

- invalid points: NaN/inf points of an organized (``height > 1``) or non-dense (``is_dense: false``)
  cloud are the camera's "no return" pixels and are dropped; in a cloud that says it is dense they are an
  error;
- size: at least ``min_points`` (64); above ``max_points`` (8192) the cloud is downsampled to that many
  points (a fixed-seed subset, so the same message always gives the same points, in every node) or
  refused (``oversize='refuse'``);
- place and units: coordinates within ``max_abs_coordinate_m`` (1 km) of the frame origin; the object
  between ``min_extent_m`` (5 mm) and ``max_extent_m`` (1.5 m) across: 80 units across is refused as
  "millimetres?";
- geometry: at least ``min_points`` distinct points, not collinear, not planar (thinner than
  ``min_thickness_m`` along its thinnest principal direction, as the physics reconstruction measures it).

Writing (``xyz_to_cloud``) produces a dense, unorganized, little-endian cloud of float32 fields.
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
_DATATYPE_NAMES = {PointField.INT8: 'INT8', PointField.UINT8: 'UINT8', PointField.INT16: 'INT16',
                   PointField.UINT16: 'UINT16', PointField.INT32: 'INT32', PointField.UINT32: 'UINT32',
                   PointField.FLOAT32: 'FLOAT32', PointField.FLOAT64: 'FLOAT64'}
_COORDINATE_TYPES = (PointField.FLOAT32, PointField.FLOAT64)
DOWNSAMPLE_SEED = 0


def viewpoint_of(single_view: bool):
    """Return a cloud's viewpoint: its frame's origin for one depth view in its camera frame, else None."""
    return (0.0, 0.0, 0.0) if single_view else None


class CloudError(ValueError):
    """A point cloud that a node cannot use; the message says what is wrong."""


@dataclass(frozen=True)
class CloudCheck:
    """Limits an input object cloud must satisfy (every node uses the defaults: one place for them)."""

    min_points: int = 64                   # after dropping invalid pixels
    max_points: int = 8192                 # larger clouds are downsampled to this (or refused)
    oversize: str = 'downsample'           # 'downsample' or 'refuse' above max_points
    max_message_points: int = 4_000_000    # a message with more is refused before it is read (48 MB of xyz)
    max_abs_coordinate_m: float = 1000.0   # an object farther from the frame origin is a units or frame error
    min_extent_m: float = 0.005            # the object's largest bounding-box side must lie in
    max_extent_m: float = 1.5              # [min_extent_m, max_extent_m]
    min_thickness_m: float = 0.002         # 2 x RMS spread along the thinnest principal direction

    def __post_init__(self):
        """Refuse limits that contradict each other."""
        if self.oversize not in ('downsample', 'refuse'):
            raise ValueError(f"oversize is {self.oversize!r}; expected 'downsample' or 'refuse'")
        if not 1 <= self.min_points <= self.max_points <= self.max_message_points:
            raise ValueError(f'need 1 <= min_points ({self.min_points}) <= max_points ({self.max_points}) '
                             f'<= max_message_points ({self.max_message_points})')
        if not 0 < self.min_extent_m < self.max_extent_m:
            raise ValueError(f'need 0 < min_extent_m ({self.min_extent_m}) < max_extent_m '
                             f'({self.max_extent_m})')


DEFAULT_CHECK = CloudCheck()


def _type_name(datatype: int) -> str:
    return _DATATYPE_NAMES.get(datatype, str(datatype))


def check_layout(msg: PointCloud2, max_points: int = DEFAULT_CHECK.max_message_points) -> None:
    """Raise CloudError unless ``msg``'s fields, steps and data length describe its data exactly."""
    width, height = int(msg.width), int(msg.height)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    n_points = width * height
    if n_points > max_points:
        raise CloudError(f'cloud has {width} x {height} = {n_points} points; at most {max_points} are '
                         'accepted in one message (downsample it before sending)')
    names = [field.name for field in msg.fields]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise CloudError(f'cloud has duplicate field(s) {duplicates}')
    extents = []
    for field in msg.fields:
        if field.datatype not in _DATATYPES:
            raise CloudError(f'field {field.name!r} has unknown datatype {field.datatype}; expected one of '
                             f'{sorted(_DATATYPES)} (sensor_msgs/PointField constants)')
        if field.count < 1:
            raise CloudError(f'field {field.name!r} has count {field.count}; expected at least 1')
        if field.name in ('x', 'y', 'z'):
            if field.count != 1:
                raise CloudError(f'field {field.name!r} has count {field.count}; expected 1 (one '
                                 'coordinate per point)')
            if field.datatype not in _COORDINATE_TYPES:
                raise CloudError(f'field {field.name!r} has datatype {_type_name(field.datatype)}; '
                                 'expected FLOAT32 or FLOAT64 coordinates in metres')
        size = _DATATYPES[field.datatype].itemsize * field.count
        extents.append((field.offset, field.offset + size, field.name))
    end = max((stop for _, stop, _ in extents), default=0)
    if n_points and point_step < end:
        last = max(extents, key=lambda extent: extent[1])
        raise CloudError(f'point_step is {point_step} bytes, but field {last[2]!r} ends at byte {end}; '
                         f'point_step must be at least {end}')
    extents.sort()
    for (start_a, stop_a, name_a), (start_b, _, name_b) in zip(extents, extents[1:]):
        if start_b < stop_a:
            raise CloudError(f'fields {name_a!r} (bytes {start_a}..{stop_a}) and {name_b!r} (from byte '
                             f'{start_b}) overlap')
    if n_points == 0:
        return
    if row_step < width * point_step:
        raise CloudError(f'row_step is {row_step} bytes; a row of {width} points of {point_step} bytes needs '
                         f'at least {width * point_step}')
    if len(msg.data) != row_step * height:
        raise CloudError(f'cloud data has {len(msg.data)} bytes; row_step * height = {row_step} x {height} '
                         f'= {row_step * height}')


def _structured_dtype(msg: PointCloud2) -> np.dtype:
    names, formats, offsets = [], [], []
    for field in msg.fields:
        base = _DATATYPES[field.datatype]
        base = base.newbyteorder('>' if msg.is_bigendian else '<')
        names.append(field.name)
        formats.append(base if field.count == 1 else (base, field.count))
        offsets.append(field.offset)
    return np.dtype({'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': msg.point_step})


def cloud_to_fields(msg: PointCloud2, max_points: int = DEFAULT_CHECK.max_message_points) -> dict:
    """Return every field of ``msg`` as a 1-D (or N x count) native-endian array, keyed by field name.

    Raises CloudError for a layout that does not add up (see ``check_layout``).
    """
    check_layout(msg, max_points)
    n_points = msg.width * msg.height
    if n_points == 0:
        return {field.name: np.zeros(0) for field in msg.fields}
    dtype = _structured_dtype(msg)
    data = bytes(msg.data)
    rows = [np.frombuffer(data, dtype=dtype, count=msg.width, offset=row * msg.row_step)
            for row in range(msg.height)]
    structured = np.concatenate(rows) if len(rows) > 1 else rows[0]
    return {name: np.asarray(structured[name]).astype(structured[name].dtype.newbyteorder('='))
            for name in dtype.names}


def downsample_indices(n_points: int, max_points: int) -> np.ndarray:
    """Sorted indices of the ``max_points`` kept of ``n_points``: a fixed-seed subset, the same everywhere."""
    if n_points <= max_points:
        return np.arange(n_points)
    return np.sort(np.random.default_rng(DOWNSAMPLE_SEED).choice(n_points, max_points, replace=False))


def extent_problem(points: np.ndarray, check: CloudCheck, what: str, too_big_hint: str,
                   too_small_hint: str = '') -> str | None:
    """Say why an object of these points (or vertices) is outside the shared size limits, or None."""
    extent = float((points.max(axis=0) - points.min(axis=0)).max())
    if extent > check.max_extent_m:
        return (f'{what} is {extent:.3g} m across; expected {"one" if what == "cloud" else "an"} object at '
                f'most {check.max_extent_m:g} m across ({too_big_hint})')
    if extent < check.min_extent_m:
        return (f'{what} is {extent * 1000:.3g} mm across; expected an object at least '
                f'{check.min_extent_m * 1000:g} mm across{too_small_hint}')
    return None


def check_object_points(points: np.ndarray, check: CloudCheck = DEFAULT_CHECK) -> None:
    """Raise CloudError unless finite points (N, 3) in metres look like one graspable object."""
    if len(points) < check.min_points:
        raise CloudError(f'cloud has {len(points)} points; need at least {check.min_points}')
    far = float(np.abs(points).max())
    if far > check.max_abs_coordinate_m:
        raise CloudError(f'cloud has a coordinate of {far:.1f} m; expected an object within '
                         f'{check.max_abs_coordinate_m:g} m of the frame origin')
    distinct = len(np.unique(points, axis=0))
    if distinct < check.min_points:
        raise CloudError(f'cloud has {len(points)} points but only {distinct} distinct; need at least '
                         f'{check.min_points} distinct points')
    problem = extent_problem(points, check, 'cloud', 'coordinates in millimetres? send metres; a whole '
                             'scene? crop the object', ' (scaled wrongly, or only noise?)')
    if problem:
        raise CloudError(problem)
    centred = points.astype(np.float64) - points.mean(axis=0)
    spread = 2 * np.linalg.svd(centred, compute_uv=False) / np.sqrt(len(points))
    if spread[1] < check.min_thickness_m:
        raise CloudError(f'cloud is collinear: its spread along its principal directions is '
                         f'{np.round(spread * 1000, 2).tolist()} mm; need a 3-D object')
    if spread[2] < check.min_thickness_m:
        raise CloudError(f'cloud is planar: its spread along its principal directions is '
                         f'{np.round(spread * 1000, 2).tolist()} mm; need a 3-D object at least '
                         f'{check.min_thickness_m * 1000:g} mm thick in every direction')


def cloud_to_xyz(msg: PointCloud2, check: CloudCheck | None = None) -> np.ndarray:
    """Return the (N, 3) float32 object points of ``msg``, N <= ``check.max_points``.

    Raises CloudError naming the problem: a malformed layout, missing x/y/z fields, NaN or inf points in a
    cloud that says it is dense, too few (distinct) points, too many with ``oversize='refuse'``, coordinates
    too far from the origin, an object too large or too small to be one in metres, collinear or planar
    points. The same message gives the same points in every node.
    """
    check = check or DEFAULT_CHECK
    names = [field.name for field in msg.fields]
    missing = [axis for axis in ('x', 'y', 'z') if axis not in names]
    if missing:
        raise CloudError(f'cloud lacks field(s) {missing}; has {names or "no fields"}')
    fields = cloud_to_fields(msg, check.max_message_points)
    points = np.stack([fields['x'], fields['y'], fields['z']], axis=-1)
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        if msg.is_dense and msg.height <= 1:
            raise CloudError(f'cloud has {int((~finite).sum())} of {len(points)} points with NaN or '
                             'inf coordinates but says is_dense; filter them (e.g. a passthrough filter) '
                             'or send is_dense: false')
        points = points[finite]          # an organized or non-dense cloud's invalid pixels
    if len(points) > check.max_points:
        if check.oversize == 'refuse':
            raise CloudError(f'cloud has {len(points)} points; at most {check.max_points} are accepted '
                             '(downsample it before sending)')
        points = points[downsample_indices(len(points), check.max_points)]
    points = points.astype(np.float32)
    if len(points) < check.min_points:
        dropped = f' after dropping {int((~finite).sum())} NaN/inf points' if not finite.all() else ''
        raise CloudError(f'cloud has {len(points)} points{dropped}; need at least {check.min_points}')
    check_object_points(points, check)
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
