"""PointNet++ set abstraction over clouds stored in farthest-point order.

Clouds are kept in FPS order (``fps_order``), so the first S points of a cloud are its S FPS centroids and
a rotation of the cloud keeps that order: no FPS runs inside the network or at a denoising step.
Neighbourhoods are the k nearest points (a fixed-size ball query).
"""
import fpsample
import numpy as np
import torch
from torch import nn
import torch.nn.functional as F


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

    def __init__(self, n_centroids: int, n_neighbours: int, in_features: int, width: int,
                 hidden: tuple | None = None):
        """Build the shared MLP over (relative xyz, point features); ``hidden`` widths, default (w, w)."""
        super().__init__()
        self.n_centroids = n_centroids
        self.n_neighbours = n_neighbours
        hidden = (width, width) if hidden is None else tuple(hidden)
        self.shared_mlp = mlp([3 + in_features, *hidden, width])

    def neighbours(self, points: torch.Tensor) -> torch.Tensor:
        """Return the k-NN indices (B, S, k) of each centroid in points (B, N, 3); rotation invariant."""
        k = min(self.n_neighbours, points.shape[1])
        return torch.cdist(points[:, :self.n_centroids], points).topk(k, dim=-1, largest=False).indices

    def forward(self, points: torch.Tensor, features: torch.Tensor | None,
                neighbours: torch.Tensor | None = None):
        """Return centroids (B, S, 3) and their features (B, S, width) of points (B, N, 3) in FPS order.

        ``neighbours`` (B or 1, S, k) from ``neighbours()`` may be passed in: rigid motions of a cloud keep
        them, so the clouds of one object under many rotations share one k-NN search.
        """
        centroids = points[:, :self.n_centroids]
        if neighbours is None:
            neighbours = self.neighbours(points)
        batch = torch.arange(points.shape[0], device=points.device).view(-1, 1, 1)
        grouped = points[batch, neighbours] - centroids.unsqueeze(2)                         # (B, S, k, 3)
        if features is not None:
            grouped = torch.cat([grouped, features[batch, neighbours]], dim=-1)
        # max_k(W x_k + b) = max_k(W x_k) + b: the last bias goes on after the pooling, k times fewer adds
        last = self.shared_mlp[-1]
        pooled = F.linear(self.shared_mlp[:-1](grouped), last.weight).amax(dim=2)
        return centroids, pooled + last.bias


class PointCloudEncoder(nn.Module):
    """PointNet++ (one or two set-abstraction levels) returning tokens (B, S, width) with positions."""

    def __init__(self, n_centroids: int, n_neighbours: int, in_features: int, width: int, levels: int = 2,
                 hidden: tuple | None = None):
        """Levels: ``2 * n_centroids`` then ``n_centroids`` centroids (levels=2), or ``n_centroids`` (1).

        ``hidden``: hidden widths of the one-level shared MLP (default: two of ``width``).
        """
        super().__init__()
        if levels == 2:
            self.levels = nn.ModuleList([
                SetAbstraction(2 * n_centroids, n_neighbours, in_features, width // 2),
                SetAbstraction(n_centroids, max(4, n_neighbours // 2), width // 2, width)])
        else:
            self.levels = nn.ModuleList([SetAbstraction(n_centroids, n_neighbours, in_features, width,
                                                        hidden)])
        self.position = nn.Linear(3, width)
        self.out = mlp([width, width, width])

    def neighbours(self, points: torch.Tensor) -> list:
        """Return the k-NN indices of every level for clouds (B, N, 3) in FPS order."""
        found = []
        for level in self.levels:
            found.append(level.neighbours(points))
            points = points[:, :level.n_centroids]
        return found

    def forward(self, points: torch.Tensor, features: torch.Tensor | None = None,
                neighbours: list | None = None) -> torch.Tensor:
        """Encode points (B, N, 3) in FPS order with optional per-point features (B, N, C)."""
        for i, level in enumerate(self.levels):
            points, features = level(points, features, None if neighbours is None else neighbours[i])
        return self.out(features + self.position(points))
