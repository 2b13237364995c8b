"""The depth-camera simulator: geometry of a view, its noise, frames, PointCloud2 and the table crop."""
import numpy as np
import pytest
import trimesh

from dexgrasp_hands.camera import (DepthNoise, look_at, OBJECT, orbit_eye, PinholeIntrinsics,
                                   remove_dominant_plane, render_depth_view, TABLE)
from dexgrasp_hands.cloud_msgs import cloud_to_fields, cloud_to_xyz

SPHERE_RADIUS_M = 0.05


@pytest.fixture(scope='module')
def sphere():
    return trimesh.creation.icosphere(subdivisions=4, radius=SPHERE_RADIUS_M)


def test_look_at_points_the_optical_axis_at_the_target():
    pose = look_at([0.4, 0.0, 0.3], [0.0, 0.0, 0.0])
    rotation = pose[:3, :3]
    assert np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(rotation), 1.0)
    forward = rotation[:, 2]
    assert np.allclose(forward, -np.array([0.4, 0.0, 0.3]) / 0.5)
    assert rotation[2, 1] < 0            # image "down" (y) points down in the world: the camera is upright
    assert np.allclose(look_at([0, 0, 0.5])[:3, 2], [0, 0, -1])    # straight down still works


def test_a_perfect_view_lies_on_the_visible_side_of_the_mesh(sphere):
    eye = orbit_eye(30.0, 20.0, 0.5)
    view = render_depth_view(sphere, look_at(eye), PinholeIntrinsics(), DepthNoise.none())
    points = view.points('object')
    assert len(points) > 500
    # On the sphere (to its faceting), and all on the half facing the camera.
    assert np.abs(np.linalg.norm(points, axis=1) - SPHERE_RADIUS_M).max() < 0.5e-3
    assert (points @ (eye / np.linalg.norm(eye)) > -1e-3).all()
    # The camera-frame cloud is the same points seen from the camera: depth = z > 0.
    camera_points = view.points('camera')
    assert (camera_points[:, 2] > 0.4).all() and (camera_points[:, 2] < 0.5).all()
    assert np.allclose(camera_points @ view.camera_pose[:3, :3].T + view.eye, points, atol=1e-9)


def test_organized_cloud_keeps_the_image_shape_with_nan_background(sphere):
    intrinsics = PinholeIntrinsics.from_fov(64, 48, 60.0)
    view = render_depth_view(sphere, look_at(orbit_eye(0, 0, 0.4)), intrinsics, DepthNoise.none())
    organized = view.points('camera', organized=True)
    assert organized.shape == (48, 64, 3)
    hit = np.isfinite(organized).all(axis=-1)
    assert hit[24, 32] and not hit[0, 0]                       # the sphere in the middle, void at the corner
    assert np.array_equal(hit, view.labels == OBJECT)
    assert np.isclose(organized[24, 32, 2], 0.4 - SPHERE_RADIUS_M, atol=2e-3)


def test_noise_dropouts_and_outliers_are_as_configured(sphere):
    pose = look_at(orbit_eye(0, 0, 0.5))
    exact = render_depth_view(sphere, pose, noise=DepthNoise.none())
    noise = DepthNoise(sigma_m=0.002, sigma_per_m2=0.0, dropout_fraction=0.1, grazing_limit_deg=90.0,
                       outlier_fraction=0.01, outlier_range_m=0.05)
    noisy = render_depth_view(sphere, pose, noise=noise, seed=3)
    seen = exact.valid
    kept = noisy.valid & seen & ~noisy.outliers
    assert 0.85 < noisy.valid[seen].mean() < 0.95                         # 10 % dropouts
    error = noisy.points_camera[kept][:, 2] - exact.points_camera[kept][:, 2]
    assert abs(error.mean()) < 3e-4 and 0.0017 < error.std() < 0.0023     # sigma 2 mm
    assert 0.003 < noisy.outliers[seen].mean() < 0.02
    same = render_depth_view(sphere, pose, noise=noise, seed=3)
    assert np.array_equal(np.isnan(same.points_camera), np.isnan(noisy.points_camera))


def test_grazing_returns_are_lost(sphere):
    pose = look_at(orbit_eye(0, 0, 0.5))
    all_returns = render_depth_view(sphere, pose, noise=DepthNoise.none()).valid.sum()
    limited = DepthNoise(0.0, 0.0, 0.0, 60.0, 0.0, 0.0)
    assert render_depth_view(sphere, pose, noise=limited).valid.sum() < 0.85 * all_returns


def test_point_cloud2_organized_and_unorganized(sphere):
    view = render_depth_view(sphere, look_at(orbit_eye(45, 30, 0.5)), PinholeIntrinsics.from_fov(80, 60, 60))
    dense = view.to_msg('object')
    assert dense.height == 1 and dense.is_dense
    assert np.allclose(cloud_to_xyz(dense), view.points('object'), atol=1e-6)
    organized = view.to_msg('camera', organized=True)
    assert (organized.height, organized.width) == (60, 80) and not organized.is_dense
    fields = cloud_to_fields(organized)
    assert len(fields['x']) == 80 * 60 and np.isnan(fields['x']).any()
    assert np.allclose(cloud_to_xyz(organized), view.points('camera'), atol=1e-6)   # NaN pixels dropped


def test_table_is_seen_and_cropped(sphere):
    lifted = sphere.copy()
    view = render_depth_view(lifted, look_at(orbit_eye(0, 45, 0.5)), PinholeIntrinsics.from_fov(160, 120, 60),
                             DepthNoise(outlier_fraction=0.0), table=True)
    everything = view.points('object')
    table_points = view.points('object', labels=(TABLE,))
    object_points = view.points('object', labels=(OBJECT,))
    assert len(table_points) > len(object_points) > 300
    assert np.allclose(table_points[:, 2], -SPHERE_RADIUS_M, atol=0.01)
    cropped, plane = remove_dominant_plane(everything)
    assert plane is not None and abs(abs(plane[2]) - 1.0) < 1e-2
    # What remains is the object: nothing of the table (beyond its noisy rim) and nearly all of the sphere.
    assert np.abs(np.linalg.norm(cropped, axis=1) - SPHERE_RADIUS_M).max() < 0.01
    assert len(cropped) > 0.9 * len(object_points) - 60
    alone, none = remove_dominant_plane(object_points)
    assert none is None and len(alone) == len(object_points)          # no dominant plane: nothing cropped


def test_bad_inputs_are_named(sphere):
    with pytest.raises(ValueError, match='eye and target coincide'):
        look_at([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match='4 x 4'):
        render_depth_view(sphere, np.eye(3))
    with pytest.raises(ValueError, match='frame'):
        render_depth_view(sphere, look_at([0.5, 0, 0])).points('world')
