"""An object as the synthesis sees it: a dense surface cloud with normals and a signed distance grid.

The cloud gives the contacts' distance to the surface and their normals (nearest sampled point); the grid
(Open3D signed distance, trilinear in torch, so differentiable) tells whether hand points are inside.
"""
from dataclasses import dataclass

import torch
import trimesh

from dexgrasp_hands.objects import load_object, object_sdf, sample_object_cloud
from dexgrasp_hands.sdf_grid import SdfGrids

_SDF_MARGIN_M = 0.03


@dataclass
class ObjectField:
    """Surface cloud (M, 3) with outward normals, a penetration subset, a SDF grid and the convex hull."""

    name: str
    points: torch.Tensor
    normals: torch.Tensor
    penetration_points: torch.Tensor
    sdf: SdfGrids                   # one grid, object frame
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
        return cls(name, torch.as_tensor(cloud.points, dtype=dtype),
                   torch.as_tensor(cloud.normals, dtype=dtype),
                   torch.as_tensor(cloud.points[::step][:n_penetration_points], dtype=dtype),
                   object_sdf(mesh, grid, _SDF_MARGIN_M, dtype=dtype), mesh.convex_hull)

    @classmethod
    def load(cls, name: str, **kwargs) -> 'ObjectField':
        """Build the field of a MultiDex object by name (``contactdb+mug``)."""
        return cls.from_mesh(name, load_object(name).mesh, **kwargs)

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (B, N) of points (B, N, 3) to the object: negative inside; grid-interpolated."""
        return self.sdf.signed_distance(points)

    def nearest(self, points: torch.Tensor):
        """Return (distance (B, N), nearest normal (B, N, 3)) of points to the surface cloud."""
        distance = torch.cdist(points, self.points.expand(points.shape[0], -1, -1))
        nearest_distance, index = distance.min(dim=-1)
        return nearest_distance, self.normals[index]
