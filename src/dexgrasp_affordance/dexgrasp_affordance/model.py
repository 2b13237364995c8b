"""OpenAD-style open-vocabulary affordance network (paper Sec. 3.4).

A compact PointNet++ (two kNN set-abstraction levels, a global level, three feature-propagation
levels) maps every point to a feature C_x in the text-embedding space; scores are the cosines
S_xy = cos(C_x, e_y) with frozen label embeddings e_y, divided by a learned temperature before the
per-point softmax over labels.
"""
import fpsample
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .config import ModelConfig


def farthest_point_indices(points: torch.Tensor, count: int) -> torch.Tensor:
    """Return (B, count) farthest-point-sample indices of (B, N, 3) points (fpsample on the CPU)."""
    batch = points.detach().to('cpu', torch.float32).numpy()
    if count >= batch.shape[1]:
        return torch.arange(batch.shape[1], device=points.device).expand(batch.shape[0], -1)
    # Starting at point 0 keeps the sampling, and so the network, deterministic for a given cloud.
    rows = [fpsample.bucket_fps_kdline_sampling(cloud, count, h=5, start_idx=0) for cloud in batch]
    return torch.as_tensor(np.stack(rows).astype(np.int64), device=points.device)


def gather(values: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """Pick rows: values (B, N, C), indices (B, ...) -> (B, ..., C)."""
    batch = torch.arange(values.shape[0], device=values.device).view(-1, *([1] * (indices.dim() - 1)))
    return values[batch, indices]


def square_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise squared distances (B, N, M) by one matmul; much faster than cdist on the CPU."""
    cross = a @ b.transpose(1, 2)
    return ((a * a).sum(-1, keepdim=True) + (b * b).sum(-1).unsqueeze(1) - 2.0 * cross).clamp_min(0.0)


class SharedMLP(nn.Module):
    """Point-wise Linear + BatchNorm + ReLU layers applied to the last axis of any (..., C) tensor.

    BatchNorm over all points of the batch, as PointNet++ does: per-vector LayerNorm would wash out
    the centimetre-scale offsets of the first layer against its bias, leaving every point the same.
    """

    def __init__(self, channels):
        """Build one Linear/BatchNorm/ReLU layer per consecutive pair of ``channels``."""
        super().__init__()
        layers = []
        for c_in, c_out in zip(channels[:-1], channels[1:]):
            layers += [nn.Linear(c_in, c_out, bias=False), nn.BatchNorm1d(c_out), nn.ReLU(inplace=True)]
        self.layers = nn.Sequential(*layers)

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        """Apply the layers point-wise."""
        shape = values.shape
        return self.layers(values.reshape(-1, shape[-1])).reshape(*shape[:-1], -1)


def _mlp(channels) -> SharedMLP:
    return SharedMLP(channels)


class SetAbstraction(nn.Module):
    """Sample centres by FPS, group their k nearest neighbours, PointNet each group, max-pool."""

    def __init__(self, centers: int, neighbours: int, channels):
        """Build the shared point MLP of a level."""
        super().__init__()
        self.centers = centers
        self.neighbours = neighbours
        self.mlp = _mlp(channels)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None):
        """Return centre coordinates (B, M, 3) and their pooled features (B, M, C)."""
        center_idx = farthest_point_indices(xyz, self.centers)
        centers = gather(xyz, center_idx)
        k = min(self.neighbours, xyz.shape[1])
        group_idx = square_distance(centers, xyz).topk(k, dim=-1, largest=False).indices
        # Offsets to the centre make the local descriptor translation invariant, as in PointNet++.
        local = gather(xyz, group_idx) - centers.unsqueeze(2)
        if features is not None:
            local = torch.cat([local, gather(features, group_idx)], dim=-1)
        return centers, self.mlp(local).max(dim=2).values


class GlobalAbstraction(nn.Module):
    """PointNet over all remaining centres: one global shape feature."""

    def __init__(self, channels):
        """Build the global point MLP."""
        super().__init__()
        self.mlp = _mlp(channels)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """Return (B, 1, C)."""
        return self.mlp(torch.cat([xyz, features], dim=-1)).max(dim=1, keepdim=True).values


class FeaturePropagation(nn.Module):
    """Interpolate coarse features to finer points (inverse-distance, 3 neighbours) and fuse."""

    def __init__(self, channels):
        """Build the fusion MLP."""
        super().__init__()
        self.mlp = _mlp(channels)

    def forward(self, fine_xyz, coarse_xyz, fine_features, coarse_features):
        """Return (B, N_fine, C)."""
        if coarse_xyz.shape[1] == 1:
            interpolated = coarse_features.expand(-1, fine_xyz.shape[1], -1)
        else:
            distance, index = square_distance(fine_xyz, coarse_xyz).topk(3, dim=-1, largest=False)
            weight = 1.0 / (distance.sqrt() + 1e-8)
            weight = weight / weight.sum(dim=-1, keepdim=True)
            interpolated = (gather(coarse_features, index) * weight.unsqueeze(-1)).sum(dim=2)
        if fine_features is not None:
            interpolated = torch.cat([interpolated, fine_features], dim=-1)
        return self.mlp(interpolated)


class PointNet2Backbone(nn.Module):
    """Per-point features from xyz, and from estimated normals when ``config.normals``.

    xyz alone cannot tell the inside of a cup from the outside 4 mm away (the same positions, opposite
    normals), which "pour" and "drink" need; normals enter the first set abstraction and the last
    feature propagation as point features, as in PointNet++.
    """

    def __init__(self, config: ModelConfig):
        """Build the levels from the config widths."""
        super().__init__()
        w = config.width
        extra = config.input_channels - 3
        self.sa1 = SetAbstraction(config.sa1_centers, config.neighbours, [3 + extra, w, w, 2 * w])
        self.sa2 = SetAbstraction(config.sa2_centers, config.neighbours, [3 + 2 * w, 2 * w, 2 * w, 4 * w])
        self.sa3 = GlobalAbstraction([3 + 4 * w, 4 * w, 8 * w])
        self.fp3 = FeaturePropagation([8 * w + 4 * w, 4 * w, 4 * w])
        self.fp2 = FeaturePropagation([4 * w + 2 * w, 4 * w, 2 * w])
        self.fp1 = FeaturePropagation([2 * w + 3 + extra, 2 * w, 2 * w])
        self.out_channels = 2 * w

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        """Map (B, N, 3 [+ 3]) normalized points [and normals] to (B, N, out_channels) features."""
        xyz = inputs[..., :3]
        point_features = inputs[..., 3:] if inputs.shape[-1] > 3 else None
        xyz1, f1 = self.sa1(xyz, point_features)
        xyz2, f2 = self.sa2(xyz1, f1)
        f3 = self.sa3(xyz2, f2)
        f2 = self.fp3(xyz2, xyz2[:, :1], f2, f3)
        f1 = self.fp2(xyz1, xyz2, f1, f2)
        return self.fp1(xyz, xyz1, inputs, f1)


class OpenAD(nn.Module):
    """Point features aligned with frozen text embeddings; logits = cos(C_x, e_y) / temperature.

    C_x = W h_x + b is the last (linear) layer of the head. The cosine is evaluated without ever
    forming the 384-d C_x: C_x . e = [h_x, 1] . ([W, b]^T e) and |C_x|^2 = [h_x, 1]^T G [h_x, 1] with
    G = [W, b]^T [W, b]. Same numbers, a fraction of the CPU time for thousands of points.
    """

    def __init__(self, config: ModelConfig):
        """Build backbone, head and temperature from ``config``."""
        super().__init__()
        self.config = config
        self.backbone = PointNet2Backbone(config)
        channels = self.backbone.out_channels
        self.hidden = nn.Sequential(nn.Linear(channels, channels), nn.ReLU(inplace=True))
        self.projection = nn.Linear(channels, config.embedding_dim)
        # Learned as log(1/temperature), as CLIP and OpenAD do, so it stays positive.
        self.logit_scale = nn.Parameter(torch.tensor(float(np.log(1.0 / config.initial_temperature))))

    def _hidden(self, xyz: torch.Tensor) -> torch.Tensor:
        if xyz.shape[-1] != self.config.input_channels:
            raise ValueError(f'the network reads {self.config.input_channels} channels per point '
                             f'(normals: {self.config.normals}); got {xyz.shape[-1]}')
        hidden = self.hidden(self.backbone(xyz))
        return torch.cat([hidden, torch.ones_like(hidden[..., :1])], dim=-1)

    def _projection_matrix(self) -> torch.Tensor:
        return torch.cat([self.projection.weight, self.projection.bias.unsqueeze(1)], dim=1)  # (D, C+1)

    def point_features(self, xyz: torch.Tensor) -> torch.Tensor:
        """Return unit-norm per-point features C_x / |C_x| in the text space (B, N, D)."""
        return F.normalize(self._hidden(xyz) @ self._projection_matrix().T, dim=-1)

    def cosine(self, xyz: torch.Tensor, label_embeddings: torch.Tensor) -> torch.Tensor:
        """Return (B, N, L) cosine similarities S_xy between point features and label embeddings."""
        hidden = self._hidden(xyz)
        matrix = self._projection_matrix()
        dots = hidden @ (matrix.T @ F.normalize(label_embeddings, dim=-1).T)
        norms = ((hidden @ (matrix.T @ matrix)) * hidden).sum(-1, keepdim=True).clamp_min(1e-12).sqrt()
        return dots / norms

    def forward(self, xyz: torch.Tensor, label_embeddings: torch.Tensor) -> torch.Tensor:
        """Return (B, N, L) logits of (B, N, 3 [+ 3 normals]) points against (L, D) label embeddings."""
        return self.cosine(xyz, label_embeddings) * self.logit_scale.clamp(max=float(np.log(100.0))).exp()


def class_weights(label_counts: np.ndarray) -> torch.Tensor:
    """Return OpenAD / 3D AffordanceNet weights (max_count / count)^(1/3); unseen classes get the largest."""
    counts = np.asarray(label_counts, dtype=np.float64)
    frequency = counts / max(counts.sum(), 1.0)
    frequency[frequency == 0] = frequency[frequency > 0].min() if (frequency > 0).any() else 1.0
    return torch.as_tensor(np.power(frequency.max() / frequency, 1.0 / 3.0), dtype=torch.float32)


def affordance_loss(logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Class-weighted NLL of the per-point softmax."""
    log_probs = F.log_softmax(logits, dim=-1)
    return F.nll_loss(log_probs.reshape(-1, log_probs.shape[-1]), labels.reshape(-1), weight=weights)


def ensemble_rotations(count: int, seed: int = 0) -> np.ndarray:
    """Return (count, 3, 3) rotations: the identity first, then ``count - 1`` random ones (fixed seed)."""
    if count < 1:
        raise ValueError(f'a rotation ensemble needs at least 1 rotation; got {count}')
    from scipy.spatial.transform import Rotation
    rotations = [np.eye(3)]
    if count > 1:
        rotations += list(Rotation.random(count - 1, random_state=seed).as_matrix().reshape(-1, 3, 3))
    return np.stack(rotations).astype(np.float32)


class RotationEnsemble(nn.Module):
    """OpenAD averaged over fixed rotations of its input (test-time augmentation).

    The network was trained on clouds in random orientations, yet its labels still move with the
    orientation; averaging the per-point softmax over a few rotations of the same (centred) cloud
    cancels part of that. ``forward`` returns the log of the mean probabilities, so every caller
    that applies a softmax or an arg-max to the logits gets the ensemble's probabilities unchanged.
    """

    def __init__(self, model: OpenAD, rotations: int, seed: int = 0):
        """Wrap ``model``; ``rotations`` = 1 is the bare network."""
        super().__init__()
        self.model = model
        self.config = model.config
        self.register_buffer('rotations', torch.as_tensor(ensemble_rotations(rotations, seed)))

    def forward(self, xyz: torch.Tensor, label_embeddings: torch.Tensor) -> torch.Tensor:
        """Return (B, N, L) log mean probabilities over the rotations of (B, N, 3 [+ 3 normals]) points."""
        total = None
        for rotation in self.rotations:
            rotated = torch.cat([part @ rotation.T for part in xyz.split(3, dim=-1)], dim=-1)
            probabilities = torch.softmax(self.model(rotated, label_embeddings), dim=-1)
            total = probabilities if total is None else total + probabilities
        return torch.log((total / len(self.rotations)).clamp_min(1e-12))
