"""The MultiHandDiffuser denoiser: predicts the noise of h_t from its conditions (paper Sec. 3.2, Fig. 2).

Conditions: time embedding (sinusoidal + MLP); object embedding (PointNet++ tokens); mask embedding and
class embedding, fused early with the pose features; hand embedding (PointNet++ tokens over the hand cloud
posed at h_t, finger labels as a fourth channel). The pose feature then cross-attends to the object tokens
and to the hand tokens, block after block.
"""
import math
from typing import NamedTuple

import torch
from torch import nn
import torch.nn.functional as F

from dexgrasp_hands.hand_specs import HAND_NAMES, POSE_DIM

from ..config import ANY, HOLD, ModelConfig
from .pointnet import mlp, PointCloudEncoder


def timestep_features(timesteps: torch.Tensor, width: int) -> torch.Tensor:
    """Sinusoidal features (B, width) of integer timesteps (B,)."""
    half = width // 2
    frequencies = torch.exp(-math.log(10000.0) * torch.arange(half, device=timesteps.device) / half)
    angles = timesteps.float().unsqueeze(1) * frequencies.unsqueeze(0)
    return torch.cat([angles.sin(), angles.cos()], dim=1)


class ObjectCondition(NamedTuple):
    """What the denoising steps need of the object: per block its tokens' keys and values, and the region.

    ``region`` (B, W): a hold-mask model's embedding of the hold region's summary (``region_summary``),
    added to the pose feature; None for other models.
    """

    keys_values: list
    region: torch.Tensor | None = None


REGION_SUMMARY = 7      # mean (3) and spread (3) of the HOLD points, and whether there are any (1)


def region_summary(points: torch.Tensor, hold: torch.Tensor) -> torch.Tensor:
    """(B, 7) mean and per-axis spread of the HOLD points of clouds (B, N, 3), and 1 where there are any.

    Rows without a region (ANY everywhere) are all zeros. The summary gives the pose feature directly
    where the region is (the per-point channel alone was learned too slowly in fine-tuning).
    """
    weights = (hold == HOLD).to(points)
    count = weights.sum(1, keepdim=True)
    share = weights / count.clamp(min=1)
    mean = (share.unsqueeze(-1) * points).sum(1)
    spread = ((share.unsqueeze(-1) * (points - mean.unsqueeze(1)) ** 2).sum(1)).clamp(min=0).sqrt()
    return torch.cat([mean, spread, (count > 0).to(points)], dim=-1)


class CrossAttention(nn.Module):
    """Pre-norm residual cross-attention from the pose token to a set of condition tokens.

    The parameters are those of ``nn.MultiheadAttention`` (so checkpoints keep their keys), but keys and
    values are a separate step (``keys_values``): the object's are computed once per sampling call instead
    of at every denoising step.
    """

    def __init__(self, width: int, n_heads: int):
        """Build the attention and its norms."""
        super().__init__()
        self.norm_query = nn.LayerNorm(width)
        self.norm_tokens = nn.LayerNorm(width)
        self.attention = nn.MultiheadAttention(width, n_heads, batch_first=True)

    def keys_values(self, tokens: torch.Tensor):
        """Return keys and values (B, H, S, W / H) of condition tokens (B, S, W)."""
        attention, width = self.attention, self.attention.embed_dim
        kv = F.linear(self.norm_tokens(tokens), attention.in_proj_weight[width:],
                      attention.in_proj_bias[width:])
        batch, n_tokens = kv.shape[:2]
        kv = kv.view(batch, n_tokens, 2, attention.num_heads, attention.head_dim).permute(2, 0, 3, 1, 4)
        return kv[0], kv[1]

    def forward(self, pose: torch.Tensor, keys_values) -> torch.Tensor:
        """Return pose (B, 1, W) updated by attending over the tokens of ``keys_values()``."""
        attention, width = self.attention, self.attention.embed_dim
        query = F.linear(self.norm_query(pose), attention.in_proj_weight[:width],
                         attention.in_proj_bias[:width])
        query = query.view(len(pose), 1, attention.num_heads, attention.head_dim).transpose(1, 2)
        attended = F.scaled_dot_product_attention(query, *keys_values)                   # (B, H, 1, d)
        return pose + attention.out_proj(attended.transpose(1, 2).reshape(len(pose), 1, width))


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

    def forward(self, pose, time_embedding, object_keys_values, hand_tokens):
        """Update the pose token (B, 1, W); the object enters as this block's precomputed keys/values."""
        pose = pose + self.time(time_embedding).unsqueeze(1)
        pose = self.object_attention(pose, object_keys_values)
        if self.hand_attention is not None:
            pose = self.hand_attention(pose, self.hand_attention.keys_values(hand_tokens))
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
        if config.use_hold_mask:
            self.region_mlp = mlp([REGION_SUMMARY, width, width])
            # zero output: a warm-started hold-mask model starts as the model it came from
            nn.init.zeros_(self.region_mlp[-1].weight)
            nn.init.zeros_(self.region_mlp[-1].bias)
        self.object_encoder = PointCloudEncoder(config.object_centroids, config.object_neighbours,
                                                1 if config.use_hold_mask else 0, width, 2)
        if config.use_hand_cloud:
            hand_features = 1 if config.use_finger_labels else 0
            self.hand_encoder = PointCloudEncoder(config.hand_centroids, config.hand_neighbours,
                                                  hand_features, width, 1, config.hand_mlp_hidden)
        self.blocks = nn.ModuleList(DenoiserBlock(width, config.n_heads, config.use_hand_cloud)
                                    for _ in range(config.n_layers))
        self.out_norm = nn.LayerNorm(width)
        self.out = nn.Linear(width, POSE_DIM)

    def encode_object(self, object_points: torch.Tensor, neighbours: list | None = None,
                      hold: torch.Tensor | None = None) -> torch.Tensor:
        """Object tokens (B, S, W) of clouds (B, N, 3) in FPS order, metres; computed once per sampling.

        ``neighbours``: the encoder's k-NN indices (``object_encoder.neighbours``), shared when the clouds
        are rotations of one cloud. ``hold`` (B, N): a hold-mask model's hold region (``config.HOLD``,
        ``KEEP_AWAY``, ``ANY``; ``object_condition`` fills None with ``ANY``); other models ignore it.
        """
        features = hold.unsqueeze(-1) if self.config.use_hold_mask else None
        return self.object_encoder(object_points / self.config.point_scale_m, features, neighbours)

    def object_condition(self, object_points: torch.Tensor, neighbours: list | None = None,
                         hold: torch.Tensor | None = None) -> ObjectCondition:
        """All that the steps need of the object: per block its tokens' keys/values, and the hold region."""
        if self.config.use_hold_mask:
            hold = (object_points.new_full(object_points.shape[:2], ANY) if hold is None
                    else hold.to(object_points))
        tokens = self.encode_object(object_points, neighbours, hold)
        keys_values = [block.object_attention.keys_values(tokens) for block in self.blocks]
        region = None
        if self.config.use_hold_mask:
            region = self.region_mlp(region_summary(object_points / self.config.point_scale_m, hold))
        return ObjectCondition(keys_values, region)

    def encode_hand(self, hand_points: torch.Tensor) -> torch.Tensor:
        """Hand tokens (B, S, W) of hand clouds (B, K, 4): xyz in metres (FPS order) and the finger label."""
        xyz = hand_points[..., :3] / self.config.point_scale_m
        labels = hand_points[..., 3:] if self.config.use_finger_labels else None
        return self.hand_encoder(xyz, labels)

    def forward(self, x_t: torch.Tensor, timesteps: torch.Tensor, mask: torch.Tensor,
                hand_class: torch.Tensor, object_condition: ObjectCondition,
                hand_points: torch.Tensor | None = None) -> torch.Tensor:
        """Predict the noise (B, 27) of x_t (B, 27); padded entries of the input are ignored (masked).

        ``object_condition``: ``object_condition(object_points)``, computed once per batch or sampling.
        """
        pose = self.pose_in(x_t * mask)
        if self.mask_mlp is not None:
            pose = pose + self.mask_mlp(mask)
        if self.config.use_class:
            pose = pose + self.class_mlp(self.class_table(hand_class))
        if object_condition.region is not None:
            pose = pose + object_condition.region
        pose = self.fuse(pose).unsqueeze(1)
        time_embedding = self.time_mlp(timestep_features(timesteps, self.config.width))
        hand_tokens = self.encode_hand(hand_points) if self.config.use_hand_cloud else None
        for block, object_keys_values in zip(self.blocks, object_condition.keys_values):
            pose = block(pose, time_embedding, object_keys_values, hand_tokens)
        return self.out(self.out_norm(pose.squeeze(1))) * mask
