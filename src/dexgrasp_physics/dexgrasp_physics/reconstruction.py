"""A watertight mesh from a bare object cloud, for robots that see the object only through a depth camera.

Normals are fitted (Open3D k-NN planes), made consistent over the surface's tangent graph and turned to
point away from the centroid on the whole; screened Poisson reconstruction gives a closed surface, which is
trimmed where almost no point supports it (Poisson balloons where the cloud is thin). The first of these
that is watertight is used: trimmed, trimmed with its holes filled, untrimmed, and as a last resort the
convex hull; MuJoCo's mass computation and the convex decomposition need a closed surface.
"""
import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree
import trimesh

MIN_POINTS = 64
MIN_THICKNESS_M = 0.002        # a cloud thinner than this in its thinnest direction is a plane, not an object
POISSON_DEPTH = 8
POISSON_THREADS = 1              # deterministic (see _poisson)
LOW_DENSITY_QUANTILE = 0.02    # Poisson vertices supported by almost no points are invented surface


class ReconstructionError(ValueError):
    """A cloud from which no object surface can be made; the message says why."""


def check_cloud(points: np.ndarray) -> np.ndarray:
    """Return the cloud as float64 (N, 3) or raise ReconstructionError (too few, NaN, flat or collinear)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ReconstructionError(f'cloud has shape {points.shape}; expected (N, 3)')
    if len(points) < MIN_POINTS:
        raise ReconstructionError(f'cloud has {len(points)} points; need at least {MIN_POINTS}')
    if not np.isfinite(points).all():
        raise ReconstructionError('cloud has NaN or inf coordinates')
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False) / np.sqrt(len(points))
    if spread[-1] * 2 < MIN_THICKNESS_M:
        raise ReconstructionError(
            f'cloud is degenerate: its spread along its principal axes is {np.round(spread * 2000, 2)} mm; '
            f'need a 3-D object at least {MIN_THICKNESS_M * 1000:g} mm thick in every direction')
    return points


def _oriented_cloud(points: np.ndarray, viewpoint=None) -> o3d.geometry.PointCloud:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
    if viewpoint is not None:        # a single view: every seen surface faces the camera
        cloud.orient_normals_towards_camera_location(np.asarray(viewpoint, dtype=np.float64))
        return cloud
    cloud.orient_normals_consistent_tangent_plane(15)
    normals = np.asarray(cloud.normals)
    if ((points - points.mean(axis=0)) * normals).sum() < 0:    # consistent, but maybe all inward
        cloud.normals = o3d.utility.Vector3dVector(-normals)
    return cloud


def oriented_normals(points: np.ndarray, viewpoint=None) -> np.ndarray:
    """Return unit normals (N, 3) of a cloud: towards ``viewpoint`` (a single view), else outward."""
    return np.asarray(_oriented_cloud(np.asarray(points, dtype=np.float64), viewpoint).normals)


def _as_trimesh(mesh: o3d.geometry.TriangleMesh) -> trimesh.Trimesh:
    result = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles), process=True)
    result.update_faces(result.nondegenerate_faces())
    result.remove_unreferenced_vertices()
    return result


def _poisson(cloud: o3d.geometry.PointCloud) -> tuple:
    """Return (trimmed, untrimmed) Poisson surfaces; the untrimmed one is closed but may balloon."""
    # One thread: Open3D's threaded solver sums in a varying order: the same cloud gave a slightly other
    # surface each time (another decomposition, other verdicts: issue 29); one thread is as fast on 2 cores.
    mesh, densities = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(cloud, depth=POISSON_DEPTH,
                                                                                n_threads=POISSON_THREADS)
    untrimmed = _as_trimesh(mesh)
    densities = np.asarray(densities)
    mesh.remove_vertices_by_mask(densities < np.quantile(densities, LOW_DENSITY_QUANTILE))
    return _as_trimesh(mesh), untrimmed


def _closed(mesh: trimesh.Trimesh) -> bool:
    return bool(len(mesh.faces) and mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0)


def reconstruct_mesh(points: np.ndarray, viewpoint=None) -> tuple:
    """Return (watertight mesh, method) for the surface the cloud (N, 3) was sampled from.

    ``viewpoint``: the camera position of a single-view cloud; normals are turned towards it (instead of
    being made consistent over the tangent graph and turned away from the centroid).

    ``method`` says which step gave the closed surface: ``poisson`` (trimmed), ``poisson+holes`` (trimmed,
    holes filled), ``poisson-untrimmed`` or ``convex-hull`` (the last resort, which loses concavities).
    """
    points = check_cloud(points)
    trimmed, untrimmed = _poisson(_oriented_cloud(points, viewpoint))
    filled = trimmed.copy()
    trimesh.repair.fill_holes(filled)
    for method, mesh in (('poisson', trimmed), ('poisson+holes', filled), ('poisson-untrimmed', untrimmed)):
        if _closed(mesh):
            trimesh.repair.fix_normals(mesh)
            return mesh, method
    hull = trimesh.Trimesh(points).convex_hull
    if not _closed(hull):
        raise ReconstructionError(f'could not make a closed surface from {len(points)} points')
    return hull, 'convex-hull'


def chamfer_mm(mesh_a: trimesh.Trimesh, mesh_b: trimesh.Trimesh, n_points: int = 10000,
               seed: int = 0) -> float:
    """Symmetric Chamfer distance between two surfaces (mean nearest-point distance both ways, / 2), mm."""
    a, _ = trimesh.sample.sample_surface(mesh_a, n_points, seed=seed)
    b, _ = trimesh.sample.sample_surface(mesh_b, n_points, seed=seed + 1)
    a_to_b = cKDTree(b).query(a)[0].mean()
    b_to_a = cKDTree(a).query(b)[0].mean()
    return float((a_to_b + b_to_a) / 2 * 1000)
