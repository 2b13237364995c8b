"""The object's geometry for the refinement and the penetration metric.

Exact signed distance to its mesh (ray casting) and a dense surface cloud with normals for the
nearest-surface look-ups.
"""
import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree
import trimesh

from dexgrasp_hands.objects import sample_object_cloud

SURFACE_SAMPLES = 8192      # ~2 mm spacing on a 10 cm object: below the 5 mm refinement band
SIGN_RAYS = 5               # odd; several rays so an edge hit does not flip a sign


class ObjectGeometry:
    """An object mesh in its frame: signed distance (negative inside) and nearest surface points."""

    def __init__(self, mesh: trimesh.Trimesh, n_surface_samples: int = SURFACE_SAMPLES, seed: int = 0):
        """Build the ray-casting scene and sample the surface cloud (``seed``)."""
        self.mesh = mesh
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32),
                                  np.asarray(mesh.faces, dtype=np.uint32))
        cloud = sample_object_cloud(mesh, n_surface_samples, seed)
        self.surface_points = cloud.points.astype(np.float64)
        self.surface_normals = cloud.normals.astype(np.float64)
        self._tree = cKDTree(self.surface_points)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) of points (..., 3) to the mesh surface, metres, negative inside."""
        points = np.asarray(points, dtype=np.float32)
        flat = points.reshape(-1, 3)
        distance = self._scene.compute_signed_distance(flat, nsamples=SIGN_RAYS).numpy()
        return distance.reshape(points.shape[:-1]).astype(np.float64)

    def approximate_signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Point-to-plane distance to the nearest surface sample: 20x faster, sign unreliable deep inside."""
        nearest, normals = self.nearest_surface(points)
        return ((np.asarray(points, dtype=np.float64) - nearest) * normals).sum(-1)

    def nearest_surface(self, points: np.ndarray) -> tuple:
        """Return (nearest surface point, its outward normal), each shaped like ``points``."""
        points = np.asarray(points, dtype=np.float64)
        _, index = self._tree.query(points.reshape(-1, 3), workers=-1)
        return (self.surface_points[index].reshape(points.shape),
                self.surface_normals[index].reshape(points.shape))
