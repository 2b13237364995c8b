"""Signed distance grids of meshes, queried by trilinear interpolation in torch (differentiable).

One implementation for every shape that needs a signed distance: the links of a hand (in their own frames)
and objects. Values come from Open3D's raycasting scene (negative inside); several rays vote on the sign,
which keeps slightly open scans usable. Beyond a grid's box the distance to the box is added, so far points
read positive and grow with distance.
"""
from dataclasses import dataclass

import numpy as np
import torch


def mesh_sdf_values(mesh, resolution: int, margin_m: float):
    """Return (lower (3,), upper (3,), values (Z, Y, X)) of a mesh's signed distance on a regular grid."""
    import open3d as o3d  # only needed when grids are built
    lower = mesh.bounds[0] - margin_m
    upper = mesh.bounds[1] + margin_m
    steps = np.linspace(0.0, 1.0, resolution)
    axes = [lower[k] + steps * (upper[k] - lower[k]) for k in range(3)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing='ij')
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    queries = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(np.float32)
    values = scene.compute_signed_distance(queries, nsamples=5)
    return lower, upper, values.numpy().reshape(z.shape)


@dataclass
class SdfGrids:
    """L signed distance grids of equal resolution: values (L, 1, Z, Y, X), boxes lower/upper (L, 3)."""

    values: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor

    @classmethod
    def from_meshes(cls, meshes, resolution: int = 40, margin_m: float = 0.01, device='cpu',
                    dtype=torch.float32) -> 'SdfGrids':
        """Build one grid per mesh, each in the mesh's own coordinates."""
        lowers, uppers, grids = zip(*(mesh_sdf_values(mesh, resolution, margin_m) for mesh in meshes))
        as_tensor = dict(device=device, dtype=dtype)
        return cls(torch.as_tensor(np.stack(grids)[:, None], **as_tensor),
                   torch.as_tensor(np.stack(lowers), **as_tensor),
                   torch.as_tensor(np.stack(uppers), **as_tensor))

    def query(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (L, P) of points (L, P, 3), each row in its grid's coordinates."""
        clamped = torch.maximum(torch.minimum(points, self.upper[:, None]), self.lower[:, None])
        outside = (points - clamped).norm(dim=-1)
        unit = 2.0 * (clamped - self.lower[:, None]) / (self.upper - self.lower)[:, None] - 1.0
        n_grids, n_points, _ = points.shape
        sampled = torch.nn.functional.grid_sample(self.values, unit.view(n_grids, 1, 1, n_points, 3),
                                                  mode='bilinear', align_corners=True)
        return sampled.view(n_grids, n_points) + outside

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (B, N) of points (B, N, 3) to a single grid (L = 1), e.g. an object."""
        if self.values.shape[0] != 1:
            raise ValueError(f'signed_distance needs one grid; this holds {self.values.shape[0]}')
        batch, n_points, _ = points.shape
        return self.query(points.reshape(1, -1, 3)).view(batch, n_points)
