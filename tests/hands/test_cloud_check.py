"""The one input check of every node (``dexgrasp_hands.cloud_msgs``).

Malformed layouts, invalid pixels, size limits, units and degenerate geometry, each refused with a CloudError
that names the problem.
"""
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField

from dexgrasp_hands.cloud_msgs import check_layout, cloud_to_fields, cloud_to_xyz, CloudCheck, CloudError, \
    xyz_to_cloud

F32, F64 = PointField.FLOAT32, PointField.FLOAT64


def _object(n=1000, seed=0, radius=0.04):
    """Return a closed 3-D object surface (sphere of ``radius`` m) of ``n`` points."""
    direction = np.random.default_rng(seed).normal(size=(n, 3))
    return (radius * direction / np.linalg.norm(direction, axis=1, keepdims=True)).astype(np.float32)


def _fields(*specs):
    return [PointField(name=name, offset=offset, datatype=datatype, count=count)
            for name, offset, datatype, count in specs]


XYZ = (('x', 0, F32, 1), ('y', 4, F32, 1), ('z', 8, F32, 1))


def test_the_issue_clouds_that_killed_the_sampler_are_refused_by_name():
    points = _object(2048)
    msg = xyz_to_cloud(points)
    msg.point_step = 4                                           # x/y/z at 0/4/8 in 4-byte points
    with pytest.raises(CloudError, match="point_step is 4 bytes, but field 'z' ends at byte 12"):
        cloud_to_xyz(msg)
    msg = xyz_to_cloud(points)
    msg.height, msg.width, msg.row_step = 2, 1024, 24576         # data holds only 2048 x 12 bytes
    with pytest.raises(CloudError, match='24576 x 2 = 49152'):
        cloud_to_xyz(msg)
    msg = xyz_to_cloud(points)
    msg.fields = _fields(('x', 0, F32, 3), ('y', 4, F32, 1), ('z', 8, F32, 1))
    with pytest.raises(CloudError, match="field 'x' has count 3; expected 1"):
        cloud_to_xyz(msg)


@pytest.mark.parametrize('change, message', [
    (lambda m: setattr(m, 'fields', _fields(('x', 0, PointField.INT16, 1), *XYZ[1:])),
     "field 'x' has datatype INT16; expected FLOAT32 or FLOAT64"),
    (lambda m: setattr(m, 'fields', _fields(('x', 0, 42, 1), *XYZ[1:])), "unknown datatype 42"),
    (lambda m: setattr(m, 'fields', _fields(*XYZ, ('rgb', 0, PointField.UINT32, 1))), 'overlap'),
    (lambda m: setattr(m, 'fields', _fields(('x', 0, F32, 1), ('y', 2, F32, 1), ('z', 8, F32, 1))),
     "'x' .* and 'y' .* overlap"),
    (lambda m: setattr(m, 'fields', _fields(*XYZ, ('x', 0, F32, 1))), 'duplicate field'),
    (lambda m: setattr(m, 'fields', _fields(*XYZ, ('i', 10, F32, 0))), 'count 0'),
    (lambda m: setattr(m, 'fields', _fields(('x', 0, F32, 1), ('y', 4, F32, 1), ('z', 10, F32, 1))),
     "field 'z' ends at byte 14"),
    (lambda m: setattr(m, 'row_step', 12), 'row_step is 12 bytes'),
    (lambda m: setattr(m, 'data', bytes(m.data)[:-1]), 'data has 11999 bytes'),
    (lambda m: setattr(m, 'data', bytes(m.data) + b'\0' * 12), 'data has 12012 bytes'),
    (lambda m: setattr(m, 'fields', XYZ and _fields(*XYZ[:2])), r"lacks field\(s\) \['z'\]"),
])
def test_malformed_layouts_are_refused(change, message):
    msg = xyz_to_cloud(_object())
    change(msg)
    with pytest.raises(CloudError, match=message):
        cloud_to_xyz(msg)


def test_padding_row_step_and_big_endian_are_read():
    points = _object(600).astype(np.float64)
    record = np.zeros((3, 200), dtype=[('z', '>f8'), ('pad', 'V4'), ('x', '>f8'), ('y', '>f8'),
                                       ('end', 'V4')])
    record['x'], record['y'], record['z'] = (points[:, i].reshape(3, 200) for i in range(3))
    rows = b''.join(row.tobytes() + b'\xff' * 16 for row in record)          # 16 bytes of row padding
    msg = PointCloud2(height=3, width=200, point_step=32, row_step=32 * 200 + 16, is_bigendian=True,
                      is_dense=True, fields=_fields(('z', 0, F64, 1), ('x', 12, F64, 1), ('y', 20, F64, 1)),
                      data=rows)
    np.testing.assert_allclose(cloud_to_xyz(msg), points, atol=1e-7)
    assert cloud_to_fields(msg)['x'].dtype == np.dtype('f8')      # native order out


def test_organized_cloud_drops_its_nan_pixels_but_a_dense_one_may_not_have_any():
    points = _object(1000)
    grid = points.copy()
    grid[::7] = np.nan
    msg = xyz_to_cloud(grid)
    msg.height, msg.width, msg.row_step, msg.is_dense = 10, 100, 1200, False
    np.testing.assert_array_equal(cloud_to_xyz(msg), points[np.isfinite(grid).all(axis=1)])
    msg = xyz_to_cloud(grid)
    with pytest.raises(CloudError, match='143 of 1000 points with NaN or inf coordinates but says is_dense'):
        cloud_to_xyz(msg)
    msg.is_dense = False                                           # an unorganized non-dense cloud
    assert len(cloud_to_xyz(msg)) == 857
    nearly_empty = np.full((1000, 3), np.nan, dtype=np.float32)
    nearly_empty[:10] = points[:10]
    msg = xyz_to_cloud(nearly_empty)
    msg.is_dense = False
    with pytest.raises(CloudError, match='10 points after dropping 990 NaN/inf points; need at least 64'):
        cloud_to_xyz(msg)


def test_degenerate_geometry_is_refused():
    with pytest.raises(CloudError, match='only 1 distinct'):
        cloud_to_xyz(xyz_to_cloud(np.tile([[0.1, 0.2, 0.3]], (500, 1))))
    line = np.outer(np.linspace(0, 0.1, 500), [1.0, 2.0, 0.5])
    with pytest.raises(CloudError, match='collinear'):
        cloud_to_xyz(xyz_to_cloud(line))
    rng = np.random.default_rng(0)
    plane = np.c_[rng.uniform(0, 0.1, (500, 2)), np.full(500, 0.7)]
    with pytest.raises(CloudError, match='planar'):
        cloud_to_xyz(xyz_to_cloud(plane))
    with pytest.raises(CloudError, match='planar'):                # a tilted plane, far from the origin
        cloud_to_xyz(xyz_to_cloud(plane @ np.linalg.qr(rng.normal(size=(3, 3)))[0] + 50.0))


def test_units_are_sane():
    with pytest.raises(CloudError, match=r'(79\.\d|80) m across; .* \(coordinates in millimetres\? send'):
        cloud_to_xyz(xyz_to_cloud(_object(radius=40.0)))           # an 8 cm mug in millimetres
    with pytest.raises(CloudError, match=r'0\.\d+ mm across; expected an object at least 5 mm across'):
        cloud_to_xyz(xyz_to_cloud(_object(radius=0.0004)))
    with pytest.raises(CloudError, match='coordinate of 5000.0 m'):
        cloud_to_xyz(xyz_to_cloud(_object() + 5000.0))
    for offset in (0.0, 2.0, 5.0, 100.0, -900.0):                  # any frame: objects far from the origin
        assert len(cloud_to_xyz(xyz_to_cloud(_object() + offset))) == 1000


def test_size_limits():
    points = _object(20000)
    kept = cloud_to_xyz(xyz_to_cloud(points))
    assert kept.shape == (8192, 3)
    np.testing.assert_array_equal(kept, cloud_to_xyz(xyz_to_cloud(points)))      # the same subset every time
    assert {tuple(p) for p in kept} <= {tuple(p) for p in points}
    with pytest.raises(CloudError, match='20000 points; at most 8192 are accepted'):
        cloud_to_xyz(xyz_to_cloud(points), CloudCheck(oversize='refuse'))
    with pytest.raises(CloudError, match=r'20000 x 1 = 20000 points; at most 10000 are accepted in one'):
        cloud_to_xyz(xyz_to_cloud(points), CloudCheck(max_message_points=10000))
    huge = PointCloud2(height=1000, width=10 ** 6, point_step=12, row_step=12 * 10 ** 6,
                       fields=_fields(*XYZ))                                     # no data needed to refuse it
    with pytest.raises(CloudError, match='at most 4000000'):
        check_layout(huge)
    with pytest.raises(ValueError, match='oversize'):
        CloudCheck(oversize='crop')
    with pytest.raises(ValueError, match='min_points'):
        CloudCheck(min_points=100, max_points=10)
