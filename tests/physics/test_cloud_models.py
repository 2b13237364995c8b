"""Collision models of clouds: shapes, single-view completion, refusals, and the judge on each model."""
import numpy as np
import pytest
import trimesh

from dexgrasp_hands.camera import DepthNoise, look_at, orbit_eye, render_depth_view
from dexgrasp_hands.objects import sample_object_cloud
from dexgrasp_physics.cloud_models import (cloud_collision_model, COLLISION_MODELS, occluded_points,
                                           voxel_model)
from dexgrasp_physics.object_geometry import ObjectGeometry
from dexgrasp_physics.reconstruction import chamfer_mm, ReconstructionError
from dexgrasp_physics.synthetic import closing_grasps
from dexgrasp_physics.validator import PhysicsValidator

TUBE_INNER_M, TUBE_OUTER_M, TUBE_HEIGHT_M = 0.025, 0.035, 0.08


@pytest.fixture(scope='module')
def tube():
    """Return an open tube: a hole through the middle that a collision model must keep."""
    return trimesh.creation.annulus(r_min=TUBE_INNER_M, r_max=TUBE_OUTER_M, height=TUBE_HEIGHT_M, sections=64)


def _box_volume(pieces) -> float:
    return sum(float(np.prod(np.ptp(v, axis=0))) for v in pieces.vertices)


def test_voxel_model_of_a_full_cloud_is_a_solid_close_to_the_mesh(cylinder):
    cloud = sample_object_cloud(cylinder, 2048, seed=0).points
    built = cloud_collision_model(cloud, 'voxels')
    assert built.method.startswith('voxels/full')
    # The pieces are axis-aligned boxes that do not overlap: their volumes add up to the solid's.
    for vertices, faces in zip(built.pieces.vertices, built.pieces.faces):
        assert vertices.shape == (8, 3) and faces.shape == (12, 3)
        assert np.isclose(trimesh.Trimesh(vertices, faces).volume, np.prod(np.ptp(vertices, axis=0)))
    assert np.isclose(_box_volume(built.pieces), built.mesh.volume, rtol=1e-6)
    assert 0.9 < built.mesh.volume / cylinder.volume < 1.4           # filled, a voxel's rim of extra
    assert chamfer_mm(built.mesh, cylinder) < 3.0
    geometry = ObjectGeometry(built.mesh)
    assert geometry.signed_distance(np.zeros((1, 3)))[0] < -0.02     # the inside is inside


def test_voxels_keep_a_hole_that_the_convex_hull_fills(tube):
    cloud = sample_object_cloud(tube, 4096, seed=0).points
    centre = np.zeros((1, 3))
    voxels = cloud_collision_model(cloud, 'voxels')
    hull = cloud_collision_model(cloud, 'convex-hull')
    assert ObjectGeometry(voxels.mesh).signed_distance(centre)[0] > 0.01      # the hole stays open
    assert ObjectGeometry(hull.mesh).signed_distance(centre)[0] < -0.01       # the hull closes it
    assert len(hull.pieces) == 1
    assert chamfer_mm(voxels.mesh, tube) < chamfer_mm(hull.mesh, tube)


def _inside_convex(vertices: np.ndarray, faces: np.ndarray, point: np.ndarray) -> bool:
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    normals = np.cross(b - a, c - a)
    return bool((((point - a) * normals).sum(axis=1) < 0).all())


def test_voxel_hulls_are_outward_convex_pieces_that_keep_the_hole(tube):
    cloud = sample_object_cloud(tube, 4096, seed=0).points
    built = cloud_collision_model(cloud, 'voxel-hulls')
    assert built.method.startswith('voxel-hulls/full') and len(built.pieces) > 4
    total = 0.0
    for vertices, faces in zip(built.pieces.vertices, built.pieces.faces):
        piece = trimesh.Trimesh(vertices, faces, process=False)
        assert piece.volume > 0 and np.isclose(piece.volume, piece.convex_hull.volume)    # convex, outward
        assert not _inside_convex(vertices, faces, np.zeros(3))                           # hole stays open
        total += piece.volume
    assert 0.8 < total / tube.volume < 1.6          # blocks overlap by a cell: a little more than the solid


def test_single_view_is_completed_behind_the_visible_side():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    eye = orbit_eye(0.0, 0.0, 0.5)
    view = render_depth_view(sphere, look_at(eye), noise=DepthNoise.none())
    points = view.points('object')
    assert points[:, 0].min() > -0.005                     # the camera on +x sees only the front half
    filled = occluded_points(points, view.eye, 0.002)
    assert filled[:, 0].min() < -0.03                       # completed to near the sphere's back (-0.04)
    assert filled[:, 0].min() > -0.05                       # and no farther than about one diameter
    for model in ('voxels', 'convex-hull'):
        built = cloud_collision_model(points, model, viewpoint=view.eye)
        assert 'single-view' in built.method
        assert ObjectGeometry(built.mesh).signed_distance(np.zeros((1, 3)))[0] < -0.02, model
        assert chamfer_mm(built.mesh, sphere) < 5.0, model
    without = cloud_collision_model(points, 'convex-hull')  # the same cloud taken as a full one: a shell
    assert without.mesh.volume < 0.6 * sphere.volume
    # Mirrored about the middle, the back is round: less than the flat back plane's slab, still most of it.
    plane = cloud_collision_model(points, 'convex-hull', viewpoint=view.eye).mesh.volume
    mirrored = cloud_collision_model(points, 'convex-hull', viewpoint=view.eye, mirror=True).mesh.volume
    assert 0.8 * sphere.volume < mirrored < plane


def test_auto_is_poisson_for_full_clouds_and_the_completed_hull_for_single_views(cylinder):
    cloud = sample_object_cloud(cylinder, 1024, seed=0).points
    assert not cloud_collision_model(cloud, 'auto').method.startswith('convex-hull/')
    eye = orbit_eye(0.0, 20.0, 0.5)
    view = render_depth_view(cylinder, look_at(eye), noise=DepthNoise.none()).points('object')
    assert cloud_collision_model(view, 'auto', viewpoint=eye).method == 'convex-hull/single-view'


def test_outliers_do_not_grow_the_model(cylinder):
    cloud = sample_object_cloud(cylinder, 2048, seed=0).points.astype(np.float64)
    outliers = np.random.default_rng(0).uniform(-0.15, 0.15, (6, 3))
    built = cloud_collision_model(np.concatenate([cloud, outliers]), 'voxels')
    assert np.abs(built.mesh.bounds).max() < 0.07


def test_bad_clouds_models_and_viewpoints_are_refused(cylinder):
    cloud = sample_object_cloud(cylinder, 512, seed=0).points
    with pytest.raises(ValueError, match="collision model 'marching'; expected one of"):
        cloud_collision_model(cloud, 'marching')
    with pytest.raises(ReconstructionError, match='has 10 points'):
        cloud_collision_model(cloud[:10], 'voxels')
    with pytest.raises(ReconstructionError, match='viewpoint'):
        cloud_collision_model(cloud, 'voxels', viewpoint=cloud.mean(axis=0))
    with pytest.raises(ReconstructionError, match='behind the viewpoint'):
        cloud_collision_model(cloud, 'voxels', viewpoint=[0.0, 0.0, 0.01])
    with pytest.raises(ValueError, match='collision model'):
        PhysicsValidator(collision_model='spheres')


def test_voxel_boxes_cover_exactly_the_filled_cells():
    rng = np.random.default_rng(2)
    points = rng.uniform(-0.03, 0.03, (3000, 3))
    _, pieces = voxel_model(points, 0.005)
    lows = np.array([v.min(axis=0) for v in pieces.vertices])
    highs = np.array([v.max(axis=0) for v in pieces.vertices])
    inside = ((points[:, None] >= lows[None] - 1e-12) & (points[:, None] <= highs[None] + 1e-12)).all(-1)
    assert inside.any(axis=1).all()                          # every point lies in a box


@pytest.mark.parametrize('model', COLLISION_MODELS)
def test_judge_on_each_model_of_a_cylinder_cloud_agrees_with_the_mesh(cache_dir, cylinder, model):
    judge = PhysicsValidator(workers=1, cache_dir=cache_dir, collision_model=model)
    try:
        truth = judge.prepare_object(mesh=cylinder)
        grasps = closing_grasps(judge.hand_model('ezgripper'), truth.geometry, 8, seed=0)
        on_mesh = judge.validate(grasps, truth)[0].extras['valid']
        target = judge.prepare_object(cloud=sample_object_cloud(cylinder, 2048, seed=1).points)
        assert target.reconstruction.startswith(model)
        on_cloud = judge.validate(grasps, target)[0].extras['valid']
    finally:
        judge.close()
    assert on_mesh.sum() >= 2
    assert (on_mesh == on_cloud).mean() >= 0.75, (model, on_mesh, on_cloud)
