"""PointNet++ set abstraction over clouds stored in farthest-point order.

Clouds are kept in FPS order (``fps_order``), so the first S points of a cloud are its S FPS centroids and
a rotation of the cloud keeps that order: no FPS runs inside the network or at a denoising step.
Neighbourhoods are the k nearest points (a fixed-size ball query).
"""
import fpsample
import numpy as np
import torch
from torch import nn


def fps_order(points: np.ndarray, n_samples: int) -> np.ndarray:
    """Return the indices (n_samples,) of farthest-point sampling from point 0, in selection order.

    When the cloud has fewer points than asked, every point is taken and the rest repeat them cyclically.
    """
    points = np.ascontiguousarray(points, dtype=np.float32)
    if len(points) == 0:
        raise ValueError('cannot sample an empty cloud')
    n_unique = min(n_samples, len(points))
    index = np.asarray(fpsample.fps_sampling(points, n_unique, start_idx=0), dtype=np.int64)
    if n_unique < n_samples:
        index = np.resize(index, n_samples)
    return index


def mlp(sizes, last_activation: bool = False) -> nn.Sequential:
    """Return a stack of Linear + GELU layers."""
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2 or last_activation:
            layers.append(nn.GELU())
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """One PointNet++ level: group k neighbours of the first ``n_centroids`` points, shared MLP, max-pool."""

    def __init__(self, n_centroids: int, n_neighbours: int, in_features: int, width: int):
        """Build the shared MLP over (relative xyz, point features)."""
        super().__init__()
        self.n_centroids = n_centroids
        self.n_neighbours = n_neighbours
        self.shared_mlp = mlp([3 + in_features, width, width, width])

    def forward(self, points: torch.Tensor, features: torch.Tensor | None):
        """Return centroids (B, S, 3) and their features (B, S, width) of points (B, N, 3) in FPS order."""
        centroids = points[:, :self.n_centroids]
        k = min(self.n_neighbours, points.shape[1])
        neighbours = torch.cdist(centroids, points).topk(k, dim=-1, largest=False).indices    # (B, S, k)
        batch = torch.arange(points.shape[0], device=points.device).view(-1, 1, 1)
        grouped = points[batch, neighbours] - centroids.unsqueeze(2)                         # (B, S, k, 3)
        if features is not None:
            grouped = torch.cat([grouped, features[batch, neighbours]], dim=-1)
        return centroids, self.shared_mlp(grouped).amax(dim=2)


class PointCloudEncoder(nn.Module):
    """PointNet++ (one or two set-abstraction levels) returning tokens (B, S, width) with positions."""

    def __init__(self, n_centroids: int, n_neighbours: int, in_features: int, width: int, levels: int = 2):
        """Levels: ``2 * n_centroids`` then ``n_centroids`` centroids (levels=2), or ``n_centroids`` (1)."""
        super().__init__()
        if levels == 2:
            self.levels = nn.ModuleList([
                SetAbstraction(2 * n_centroids, n_neighbours, in_features, width // 2),
                SetAbstraction(n_centroids, max(4, n_neighbours // 2), width // 2, width)])
        else:
            self.levels = nn.ModuleList([SetAbstraction(n_centroids, n_neighbours, in_features, width)])
        self.position = nn.Linear(3, width)
        self.out = mlp([width, width, width])

    def forward(self, points: torch.Tensor, features: torch.Tensor | None = None) -> torch.Tensor:
        """Encode points (B, N, 3) in FPS order with optional per-point features (B, N, C)."""
        for level in self.levels:
            points, features = level(points, features)
        return self.out(features + self.position(points))
