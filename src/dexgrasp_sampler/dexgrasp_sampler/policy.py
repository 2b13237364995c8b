"""MultiHandDiffuser: denoiser + noise scheduler + normalizer; exposes ``compute_loss`` and ``predict``.

Frames: the network works in the object frame rotated by R^-1 (``HandModel.canonical_h``): the hand's base
rotation is the identity there. ``compute_loss`` gets batches already in that frame (the dataset rotates
the object cloud by R^T per grasp); ``predict`` draws a random rotation R per grasp, rotates the object
cloud by R^T, denoises h = (t', theta) and returns the grasp rotated back: (R, R t', theta).
"""
from typing import NamedTuple

import torch
from torch import nn

from dexgrasp_hands.hand_specs import hand_spec

from .config import SamplerConfig
from .guidance import PenetrationGuidance, UNGUIDED
from .hand_cloud import HandCloudBank
from .model.denoiser import MultiHandDenoiser
from .model.normalizer import PoseNormalizer
from .scheduler import NoiseScheduler

SAMPLER_KINDS = ('ddim', 'ddpm')
# Grasps denoised together. Memory grows with the batch (1024 ShadowHand grasps at once took 590 MB more
# than at rest); parts get the same noise and rotations, so the same grasps up to float rounding (1e-6 m).
MAX_BATCH = 256


class RegionGuidance(NamedTuple):
    """Classifier-free guidance towards a hold region: eps = eps(no region) + w (eps(region) - eps(none)).

    A hold-mask model fine-tuned from the whole-object one follows its region only weakly (the noise
    loss barely rewards where the hand goes); a weight w > 1 amplifies what it learned.
    """

    with_region: object         # the denoiser's ObjectCondition with the region
    without: object             # and without (ANY)
    weight: float


def random_rotations(n: int, generator: torch.Generator | None = None, dtype=torch.float32) -> torch.Tensor:
    """Return uniform random rotation matrices (n, 3, 3) (normalized Gaussian quaternions), by generator."""
    q = torch.randn(n, 4, generator=generator, dtype=torch.float64)
    q = q / q.norm(dim=1, keepdim=True)
    w, x, y, z = q.unbind(1)
    rotation = torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], dim=1).view(n, 3, 3)
    return rotation.to(dtype)


def rotate_into_grasp_frame(object_points: torch.Tensor, rotation: torch.Tensor) -> torch.Tensor:
    """Object points (N, 3) or (B, N, 3) expressed in the frame rotated by R (B, 3, 3): R^T p."""
    if object_points.dim() == 2:
        return torch.einsum('bji,nj->bni', rotation, object_points)
    return torch.einsum('bji,bnj->bni', rotation, object_points)


class MultiHandDiffuser(nn.Module):
    """The policy: ``compute_loss(batch)`` for training, ``predict(obs)`` for sampling."""

    def __init__(self, config: SamplerConfig, normalizer: PoseNormalizer | None = None):
        """Build the network; the normalizer comes fitted (training) or from a state_dict (loading)."""
        super().__init__()
        self.config = config
        self.network = MultiHandDenoiser(config.model)
        self.normalizer = normalizer if normalizer is not None else PoseNormalizer()
        self.scheduler = NoiseScheduler(config.diffusion)
        self.hand_clouds = HandCloudBank(config.model.hand_points)
        self.loss_generator = None      # the training loop sets a seeded torch.Generator here

    def forward(self, batch: dict) -> torch.Tensor:
        """Return ``compute_loss`` (so DistributedDataParallel can wrap the policy)."""
        return self.compute_loss(batch, self.loss_generator)

    def _hand_points(self, x_t: torch.Tensor, hand_class: torch.Tensor):
        if not self.config.model.use_hand_cloud:
            return None
        h = self.normalizer.clamp(self.normalizer.denormalize(x_t, hand_class), hand_class)
        return self.hand_clouds.points(h, hand_class)

    def compute_loss(self, batch: dict, generator: torch.Generator | None = None) -> torch.Tensor:
        """Masked L1 noise-prediction loss, mean over real entries: sum |M (eps_hat - eps)| / sum M.

        batch: ``h`` (B, 27) canonical poses (metres, radians), ``mask`` (B, 27), ``hand_class`` (B,),
        ``object_points`` (B, N, 3) in the same rotated frame, FPS order; optional ``object_neighbours``
        (the object encoder's k-NN indices, see ``TrainingData.batch``), ``object_hold`` (B, N) (a hold-mask
        model's hold regions). Padded entries of ``h`` play no
        role.
        """
        mask, hand_class = batch['mask'], batch['hand_class']
        x0 = self.normalizer.normalize(batch['h'], hand_class)
        device = x0.device
        timesteps = torch.randint(0, self.scheduler.n_steps, (len(x0),), generator=generator).to(device)
        noise = torch.randn(x0.shape, generator=generator).to(device) * mask
        x_t = self.scheduler.add_noise(x0, noise, timesteps) * mask
        condition = self.network.object_condition(batch['object_points'], batch.get('object_neighbours'),
                                                  batch.get('object_hold'))
        hand_points = self._hand_points(x_t, hand_class)
        eps = self.network(x_t, timesteps, mask, hand_class, condition, hand_points)
        return (mask * (eps - noise).abs()).sum() / mask.sum()

    @torch.no_grad()     # not inference_mode: collision guidance differentiates the FK inside
    def predict(self, obs: dict) -> dict:
        """Sample grasps for one object cloud and one hand.

        obs: ``object_points`` (N, 3) centred, FPS order, metres; ``hand`` (name); ``num_grasps``;
        optional ``sampler`` ('ddim' | 'ddpm', default 'ddim'), ``steps`` (DDIM steps, default 10),
        ``generator`` (torch.Generator on the CPU, for determinism), ``rotation`` (n, 3, 3) to use
        instead of random ones; ``guidance`` (a ``guidance.GuidanceConfig``, default unguided) with
        ``object_normals`` (N, 3), outward unit normals of ``object_points`` (needed when guided);
        ``object_hold`` (N,) or (n, N): a hold-mask model's hold region, one for all or one per grasp, with
        ``hold_weight`` (default 1: the model as trained; > 1: ``RegionGuidance``). Returns
        ``rotation`` (n, 3, 3), ``translation`` (n, 3), ``theta`` (n, dof) in the object frame,
        ``h_canonical`` (n, 27) and ``hand``.
        """
        spec = hand_spec(obs['hand'])
        kind = obs.get('sampler', 'ddim')
        if kind not in SAMPLER_KINDS:
            raise ValueError(f'sampler {kind!r}; expected one of {list(SAMPLER_KINDS)}')
        n = int(obs['num_grasps'])
        generator = obs.get('generator')
        device = self.normalizer.joint_mask.device
        rotation = obs.get('rotation')
        if rotation is None:
            rotation = random_rotations(n, generator)
        rotation = rotation.to(device=device, dtype=torch.float32)
        hand_class = torch.full((n,), spec.class_id, dtype=torch.long, device=device)
        mask = self.normalizer.joint_mask[hand_class]
        object_points = torch.as_tensor(obs['object_points'], dtype=torch.float32, device=device)
        hold = obs.get('object_hold')
        if hold is not None:
            hold = torch.as_tensor(hold, dtype=torch.float32, device=device).expand(n, len(object_points))
        # the n rotated copies of the cloud have the same k-NN: one search on the cloud as given
        neighbours = self.network.object_encoder.neighbours(object_points.unsqueeze(0))
        x = torch.randn((n, mask.shape[1]), generator=generator).to(device) * mask
        # Each grasp sees its own rotated copy of the cloud, so memory grows with the batch: denoise in parts.
        parts = [slice(start, start + MAX_BATCH) for start in range(0, n, MAX_BATCH)]
        h = torch.cat([self._denoise(obs, spec, x[part], rotation[part], hand_class[part], mask[part],
                                     object_points, neighbours, None if hold is None else hold[part],
                                     generator) for part in parts])
        dof = int(mask[0].sum().item()) - 3
        translation = torch.einsum('bij,bj->bi', rotation, h[:, :3])
        return {'hand': spec.name, 'rotation': rotation, 'translation': translation, 'theta': h[:, 3:3 + dof],
                'h_canonical': h}

    def _denoise(self, obs: dict, spec, x, rotation, hand_class, mask, object_points, neighbours, hold,
                 generator) -> torch.Tensor:
        """Return the canonical poses h (n, 27) of one part of a batch: noise ``x`` (n, 27) denoised."""
        kind = obs.get('sampler', 'ddim')
        rotated = rotate_into_grasp_frame(object_points, rotation)
        condition = self.network.object_condition(rotated, neighbours, hold)
        weight = float(obs.get('hold_weight', 1.0))
        if hold is not None and weight != 1.0:
            condition = RegionGuidance(condition, self.network.object_condition(rotated, neighbours), weight)
        guidance = self._guidance(obs, spec, rotation, object_points)
        if kind == 'ddpm':
            for t in range(self.scheduler.n_steps - 1, -1, -1):
                eps = self._eps(x, t, mask, hand_class, condition)
                x = self.scheduler.ddpm_step(eps, t, x, generator) * mask
        else:
            timesteps = self.scheduler.ddim_timesteps(int(obs.get('steps', 10)))
            guided_from = len(timesteps) - guidance.config.last_steps if guidance else len(timesteps)
            for k, (t, t_previous) in enumerate(zip(timesteps, timesteps[1:] + [-1])):
                eps = self._eps(x, t, mask, hand_class, condition)
                if guidance is not None and guidance.config.guides_steps and k >= guided_from:
                    x0 = self.scheduler.predict_x0(x_t=x, eps=eps, t=t)
                    h0 = self.normalizer.clamp(self.normalizer.denormalize(x0, hand_class), hand_class)
                    h0 = guidance.step(h0, guidance.config.scale)
                    x0 = self.normalizer.normalize(h0, hand_class)
                    x = self.scheduler.ddim_step_from_x0(x0, t, t_previous, x) * mask
                else:
                    x = self.scheduler.ddim_step(eps, t, t_previous, x) * mask
        h = self.normalizer.clamp(self.normalizer.denormalize(x, hand_class), hand_class)
        if guidance is not None and guidance.config.refines:
            h = self.normalizer.clamp(guidance.refine(h), hand_class)
        return h

    def _guidance(self, obs: dict, spec, rotation, object_points) -> PenetrationGuidance | None:
        config = obs.get('guidance') or UNGUIDED
        if not config.active:
            return None
        normals = obs.get('object_normals')
        if normals is None:
            raise ValueError(f'guidance {config.mode!r} needs object_normals (N, 3) with the object points')
        return PenetrationGuidance(self.hand_clouds.model(spec.class_id), object_points, normals, config,
                                   rotation)

    def _eps(self, x, t: int, mask, hand_class, condition):
        timesteps = torch.full((len(x),), t, dtype=torch.long, device=x.device)
        hand_points = self._hand_points(x, hand_class)
        if isinstance(condition, RegionGuidance):
            with_region = self.network(x, timesteps, mask, hand_class, condition.with_region, hand_points)
            without = self.network(x, timesteps, mask, hand_class, condition.without, hand_points)
            return without + condition.weight * (with_region - without)
        return self.network(x, timesteps, mask, hand_class, condition, hand_points)
