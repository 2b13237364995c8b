"""Unsigned distance of points to a mesh with Open3D's raycasting scene (trimesh's needs rtree)."""
import numpy as np
import open3d as o3d


def mesh_distance(mesh, points) -> np.ndarray:
    """Return the distance (N,) of each point to the surface of a trimesh mesh."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    return scene.compute_distance(np.asarray(points, dtype=np.float32)).numpy()


def signed_mesh_distance(mesh, points) -> np.ndarray:
    """Return the signed distance (N,) of each point to a watertight mesh: negative inside."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    return scene.compute_signed_distance(np.asarray(points, dtype=np.float32)).numpy()
