"""PointCloud2 and GraspArray conversions, with their error messages."""
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from dexgrasp_hands.cloud_msgs import cloud_to_xyz, CloudCheck, CloudError, xyz_to_cloud
from dexgrasp_hands.grasp_msgs import GraspMessageError, grasp_set_to_msg, msg_to_grasp_set
from dexgrasp_hands.grasp_set import GraspSet, read_metadata
from dexgrasp_hands.hand_model import HandModel
from scipy.spatial.transform import Rotation


def test_cloud_round_trip_with_extra_field():
    points = np.random.default_rng(0).normal(scale=0.03, size=(100, 3)).astype(np.float32)
    msg = xyz_to_cloud(points, Header(frame_id='camera'), {'score': np.arange(100)})
    assert [f.name for f in msg.fields] == ['x', 'y', 'z', 'score']
    assert np.array_equal(cloud_to_xyz(msg), points)


def test_cloud_with_padding_and_float64_is_read():
    points = np.random.default_rng(1).normal(scale=0.03, size=(80, 3))
    record = np.zeros(80, dtype=[('x', '<f8'), ('y', '<f8'), ('z', '<f8'), ('rgb', '<u4'), ('pad', 'V4')])
    record['x'], record['y'], record['z'] = points.T
    msg = PointCloud2(height=1, width=80, point_step=32, row_step=32 * 80, is_dense=True,
                      fields=[PointField(name=n, offset=8 * i, datatype=PointField.FLOAT64, count=1)
                              for i, n in enumerate('xyz')]
                      + [PointField(name='rgb', offset=24, datatype=PointField.UINT32, count=1)],
                      data=record.tobytes())
    assert np.allclose(cloud_to_xyz(msg), points, atol=1e-6)


def test_bad_clouds_are_named():
    with pytest.raises(CloudError, match='0 points; need at least 64'):
        cloud_to_xyz(xyz_to_cloud(np.zeros((0, 3))))
    nan_points = np.ones((100, 3))
    nan_points[5] = np.nan
    with pytest.raises(CloudError, match='1 of 100 points with NaN'):
        cloud_to_xyz(xyz_to_cloud(nan_points))
    with pytest.raises(CloudError, match=r"lacks field\(s\) \['z'\]"):
        msg = xyz_to_cloud(np.ones((100, 3)))
        msg.fields = msg.fields[:2]
        cloud_to_xyz(msg)
    with pytest.raises(CloudError, match=r'coordinate of 5000\.\d m'):
        cloud_to_xyz(xyz_to_cloud(np.random.default_rng(2).normal(scale=0.03, size=(100, 3)) + 5000.0),
                     CloudCheck())


def test_grasp_array_round_trip(tmp_path):
    model = HandModel('allegro')
    rotation = Rotation.random(3, random_state=0).as_matrix()
    grasps = GraspSet('allegro', rotation, np.ones((3, 3)) * 0.1, model.random_theta(3).numpy().astype(float),
                      object_name='contactdb+mug')
    msg = grasp_set_to_msg(grasps, model.joint_names, Header(frame_id='table'), request_id='r1')
    assert msg.grasps[0].pose.header.frame_id == 'table' and msg.grasps[2].hand_class == 3
    back = msg_to_grasp_set(msg, model.joint_names)
    assert np.allclose(back.rotation, grasps.rotation, atol=1e-9)
    assert np.allclose(back.theta, grasps.theta)
    path = grasps.save(tmp_path / 'grasps.npz')
    np.testing.assert_allclose(GraspSet.load(path).theta, grasps.theta, atol=1e-6)    # float32 rows


def test_grasp_files_keep_extras_dtypes_and_metadata_and_read_format_1(tmp_path):
    n = 4
    rng = np.random.default_rng(1)
    extras = {'valid': np.array([1, 0, 1, 1], bool),
              'contact_index': rng.integers(0, 900, (n, 4)).astype(np.int16),
              'displacement_m': rng.normal(size=(n, 6)), 'id': np.arange(n, dtype=np.int64) + 2**40,
              'failure_reason': np.array(['', 'slipped', '', 'x'])}
    grasps = GraspSet('barrett', Rotation.random(n, random_state=1).as_matrix(), rng.normal(size=(n, 3)),
                      rng.normal(size=(n, 8)), 'ycb+apple', 'object', extras)
    path = grasps.save(tmp_path / 'grasps.npz', metadata={'seed': 3})
    back = GraspSet.load(path)
    assert read_metadata(path) == {'seed': 3} and (back.hand, back.object_name, back.frame_id) == (
        'barrett', 'ycb+apple', 'object')
    for key, value in extras.items():
        assert back.extras[key].dtype == value.dtype and back.extras[key].shape == value.shape, key
    assert np.array_equal(back.extras['id'], extras['id'])            # 64-bit integers stay exact
    assert np.array_equal(back.extras['contact_index'], extras['contact_index'])
    assert back.extras['failure_reason'].tolist() == extras['failure_reason'].tolist()
    np.testing.assert_allclose(back.rotation, grasps.rotation, atol=1e-6)
    np.testing.assert_allclose(back.extras['displacement_m'], extras['displacement_m'], rtol=1e-6)
    np.savez_compressed(tmp_path / 'old.npz', format_version=1, hand='barrett', object_name='ycb+apple',
                        frame_id='object', rotation=grasps.rotation, translation=grasps.translation,
                        theta=grasps.theta, extra_valid=extras['valid'])
    old = GraspSet.load(tmp_path / 'old.npz')
    assert np.array_equal(old.theta, grasps.theta) and old.extras['valid'].tolist() == [1, 0, 1, 1]
    assert read_metadata(tmp_path / 'old.npz') == {}
    np.savez_compressed(tmp_path / 'future.npz', format_version=7)
    with pytest.raises(ValueError, match='grasp file format 7; this code reads 1, 2'):
        GraspSet.load(tmp_path / 'future.npz')


def test_bad_grasp_arrays_are_named():
    model = HandModel('barrett')
    grasps = GraspSet('barrett', np.eye(3)[None], np.zeros((1, 3)), np.zeros((1, 8)))
    msg = grasp_set_to_msg(grasps, model.joint_names, Header(frame_id='f'))
    msg.grasps[0].posture.name = msg.grasps[0].posture.name[:-1]
    msg.grasps[0].posture.position = msg.grasps[0].posture.position[:-1]
    with pytest.raises(GraspMessageError, match='missing'):
        msg_to_grasp_set(msg, model.joint_names)
    with pytest.raises(ValueError, match='NaN'):
        GraspSet('barrett', np.eye(3)[None], np.full((1, 3), np.nan), np.zeros((1, 8)))


def test_a_hand_class_naming_another_hand_is_refused_and_an_unset_one_passes():
    model = HandModel('barrett')
    grasps = GraspSet('barrett', np.eye(3)[None].repeat(2, 0), np.zeros((2, 3)), np.zeros((2, 8)))
    msg = grasp_set_to_msg(grasps, model.joint_names, Header(frame_id='f'))
    assert [g.hand_class for g in msg.grasps] == [1, 1]
    msg.grasps[1].hand_class = 4
    with pytest.raises(GraspMessageError, match=r'grasp 1: hand_class 4 is the class of shadowhand, but '
                                                r'hand_name is barrett \(class 1\)'):
        msg_to_grasp_set(msg, model.joint_names)
    msg.grasps[1].hand_class = 200
    with pytest.raises(GraspMessageError, match='hand_class 200 is no hand'):
        msg_to_grasp_set(msg, model.joint_names)
    msg.grasps[1].hand_class = 0      # as a Grasp is constructed: the name decides
    assert len(msg_to_grasp_set(msg, model.joint_names)) == 2
