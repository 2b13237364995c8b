"""The MultiHandDiffuser denoiser: predicts the noise of h_t from its conditions (paper Sec. 3.2, Fig. 2).

Conditions: time embedding (sinusoidal + MLP); object embedding (PointNet++ tokens); mask embedding and
class embedding, fused early with the pose features; hand embedding (PointNet++ tokens over the hand cloud
posed at h_t, finger labels as a fourth channel). The pose feature then cross-attends to the object tokens
and to the hand tokens, block after block.
"""
import math

import torch
from torch import nn

from dexgrasp_hands.hand_specs import HAND_NAMES, POSE_DIM

from ..config import ModelConfig
from .pointnet import mlp, PointCloudEncoder


def timestep_features(timesteps: torch.Tensor, width: int) -> torch.Tensor:
    """Sinusoidal features (B, width) of integer timesteps (B,)."""
    half = width // 2
    frequencies = torch.exp(-math.log(10000.0) * torch.arange(half, device=timesteps.device) / half)
    angles = timesteps.float().unsqueeze(1) * frequencies.unsqueeze(0)
    return torch.cat([angles.sin(), angles.cos()], dim=1)


class CrossAttention(nn.Module):
    """Pre-norm residual cross-attention from the pose token to a set of condition tokens."""

    def __init__(self, width: int, n_heads: int):
        """Build the attention and its norms."""
        super().__init__()
        self.norm_query = nn.LayerNorm(width)
        self.norm_tokens = nn.LayerNorm(width)
        self.attention = nn.MultiheadAttention(width, n_heads, batch_first=True)

    def forward(self, pose: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Return pose (B, 1, W) updated by attending over tokens (B, S, W)."""
        keys = self.norm_tokens(tokens)
        attended, _ = self.attention(self.norm_query(pose), keys, keys, need_weights=False)
        return pose + attended


class DenoiserBlock(nn.Module):
    """Time injection, cross-attention to object (and hand) tokens, then an MLP."""

    def __init__(self, width: int, n_heads: int, use_hand: bool):
        """Build one block."""
        super().__init__()
        self.time = nn.Linear(width, width)
        self.object_attention = CrossAttention(width, n_heads)
        self.hand_attention = CrossAttention(width, n_heads) if use_hand else None
        self.norm = nn.LayerNorm(width)
        self.mlp = mlp([width, 4 * width, width])

    def forward(self, pose, time_embedding, object_tokens, hand_tokens):
        """Update the pose token (B, 1, W)."""
        pose = pose + self.time(time_embedding).unsqueeze(1)
        pose = self.object_attention(pose, object_tokens)
        if self.hand_attention is not None:
            pose = self.hand_attention(pose, hand_tokens)
        return pose + self.mlp(self.norm(pose))


class MultiHandDenoiser(nn.Module):
    """epsilon_hat(h_t, t | object, mask, class, hand cloud); h is the normalized, masked (B, 27) vector."""

    def __init__(self, config: ModelConfig):
        """Build the embeddings, encoders and blocks that ``config`` asks for."""
        super().__init__()
        self.config = config
        width = config.width
        self.pose_in = mlp([POSE_DIM, width, width])
        self.time_mlp = mlp([width, width, width])
        self.mask_mlp = mlp([POSE_DIM, width, width]) if config.use_mask else None
        if config.use_class:
            self.class_table = nn.Embedding(len(HAND_NAMES), width)
            self.class_mlp = mlp([width, width])
        self.fuse = mlp([width, width, width])
        self.object_encoder = PointCloudEncoder(config.object_centroids, config.object_neighbours, 0, width,
                                                2)
        if config.use_hand_cloud:
            hand_features = 1 if config.use_finger_labels else 0
            self.hand_encoder = PointCloudEncoder(config.hand_centroids, config.hand_neighbours,
                                                  hand_features, width, 1)
        self.blocks = nn.ModuleList(DenoiserBlock(width, config.n_heads, config.use_hand_cloud)
                                    for _ in range(config.n_layers))
        self.out_norm = nn.LayerNorm(width)
        self.out = nn.Linear(width, POSE_DIM)

    def encode_object(self, object_points: torch.Tensor) -> torch.Tensor:
        """Object tokens (B, S, W) of clouds (B, N, 3) in FPS order, metres; computed once per sampling."""
        return self.object_encoder(object_points / self.config.point_scale_m)

    def encode_hand(self, hand_points: torch.Tensor) -> torch.Tensor:
        """Hand tokens (B, S, W) of hand clouds (B, K, 4): xyz in metres (FPS order) and the finger label."""
        xyz = hand_points[..., :3] / self.config.point_scale_m
        labels = hand_points[..., 3:] if self.config.use_finger_labels else None
        return self.hand_encoder(xyz, labels)

    def forward(self, x_t: torch.Tensor, timesteps: torch.Tensor, mask: torch.Tensor,
                hand_class: torch.Tensor, object_tokens: torch.Tensor,
                hand_points: torch.Tensor | None = None) -> torch.Tensor:
        """Predict the noise (B, 27) of x_t (B, 27); padded entries of the input are ignored (masked)."""
        pose = self.pose_in(x_t * mask)
        if self.mask_mlp is not None:
            pose = pose + self.mask_mlp(mask)
        if self.config.use_class:
            pose = pose + self.class_mlp(self.class_table(hand_class))
        pose = self.fuse(pose).unsqueeze(1)
        time_embedding = self.time_mlp(timestep_features(timesteps, self.config.width))
        hand_tokens = self.encode_hand(hand_points) if self.config.use_hand_cloud else None
        for block in self.blocks:
            pose = block(pose, time_embedding, object_tokens, hand_tokens)
        return self.out(self.out_norm(pose.squeeze(1))) * mask
