"""An object as the synthesis sees it: a dense surface cloud with normals and a signed distance grid.

The cloud gives the contacts' distance to the surface and their normals (nearest sampled point); the grid
(Open3D signed distance, trilinear in torch, so differentiable) tells whether hand points are inside.
"""
from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from dexgrasp_hands.objects import load_object, sample_object_cloud

_SDF_MARGIN_M = 0.03


@dataclass
class ObjectField:
    """Surface cloud (M, 3) with outward normals, a penetration subset, a SDF grid and the convex hull."""

    name: str
    points: torch.Tensor
    normals: torch.Tensor
    penetration_points: torch.Tensor
    sdf_grid: torch.Tensor          # (1, 1, Z, Y, X)
    sdf_lower: torch.Tensor         # (3,)
    sdf_upper: torch.Tensor         # (3,)
    hull: trimesh.Trimesh

    @classmethod
    def from_mesh(cls, name: str, mesh: trimesh.Trimesh, n_points: int = 2048,
                  n_penetration_points: int = 128, grid: int = 48, seed: int = 0,
                  dtype=torch.float32) -> 'ObjectField':
        """Sample the cloud and compute the signed distance grid of a mesh (object frame, metres)."""
        cloud = sample_object_cloud(mesh, n_points, seed)
        if len(cloud.points) < 16:
            raise ValueError(f'{name}: surface cloud has {len(cloud.points)} points; need at least 16')
        step = max(1, len(cloud.points) // n_penetration_points)
        lower, upper, values = _sdf_grid(mesh, grid)
        return cls(name, torch.as_tensor(cloud.points, dtype=dtype),
                   torch.as_tensor(cloud.normals, dtype=dtype),
                   torch.as_tensor(cloud.points[::step][:n_penetration_points], dtype=dtype),
                   torch.as_tensor(values, dtype=dtype)[None, None], torch.as_tensor(lower, dtype=dtype),
                   torch.as_tensor(upper, dtype=dtype), mesh.convex_hull)

    @classmethod
    def load(cls, name: str, **kwargs) -> 'ObjectField':
        """Build the field of a MultiDex object by name (``contactdb+mug``)."""
        return cls.from_mesh(name, load_object(name).mesh, **kwargs)

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (B, N) of points (B, N, 3) to the object: negative inside; grid-interpolated."""
        batch, n_points, _ = points.shape
        lower, upper = self.sdf_lower, self.sdf_upper
        clamped = torch.maximum(torch.minimum(points, upper), lower)
        outside = (points - clamped).norm(dim=-1)
        unit = 2.0 * (clamped - lower) / (upper - lower) - 1.0
        sampled = torch.nn.functional.grid_sample(self.sdf_grid, unit.reshape(1, 1, 1, -1, 3),
                                                  mode='bilinear', align_corners=True)
        return sampled.reshape(batch, n_points) + outside

    def nearest(self, points: torch.Tensor):
        """Return (distance (B, N), nearest normal (B, N, 3)) of points to the surface cloud."""
        distance = torch.cdist(points, self.points.expand(points.shape[0], -1, -1))
        nearest_distance, index = distance.min(dim=-1)
        return nearest_distance, self.normals[index]


def _sdf_grid(mesh: trimesh.Trimesh, grid: int):
    import open3d as o3d  # only at construction
    lower = mesh.bounds[0] - _SDF_MARGIN_M
    upper = mesh.bounds[1] + _SDF_MARGIN_M
    steps = np.linspace(0.0, 1.0, grid)
    axes = [lower[k] + steps * (upper[k] - lower[k]) for k in range(3)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing='ij')
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    queries = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(np.float32)
    try:  # several rays vote on inside/outside: robust to small holes in non-watertight scans
        values = scene.compute_signed_distance(queries, nsamples=5)
    except TypeError:
        values = scene.compute_signed_distance(queries)
    return lower, upper, values.numpy().reshape(z.shape)
