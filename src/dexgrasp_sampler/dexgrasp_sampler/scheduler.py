"""DDPM noise schedule, ancestral DDPM steps and deterministic DDIM steps (few-step sampling)."""
import math

import torch

from .config import DiffusionConfig


def _betas(config: DiffusionConfig) -> torch.Tensor:
    steps = config.n_steps
    if config.schedule == 'linear':
        scale = 1000.0 / steps
        return torch.linspace(config.beta_start * scale, min(config.beta_end * scale, 0.999), steps,
                              dtype=torch.float64)
    s = 0.008
    x = torch.linspace(0, steps, steps + 1, dtype=torch.float64)
    alphas_cumprod = torch.cos(((x / steps) + s) / (1 + s) * math.pi * 0.5) ** 2
    alphas_cumprod = alphas_cumprod / alphas_cumprod[0]
    return (1 - alphas_cumprod[1:] / alphas_cumprod[:-1]).clamp(max=0.999)


class NoiseScheduler:
    """The forward process q(x_t | x_0) and the reverse steps, for T = ``config.n_steps``."""

    def __init__(self, config: DiffusionConfig):
        """Precompute the schedule (float64, used as float32)."""
        self.config = config
        self.n_steps = config.n_steps
        betas = _betas(config)
        alphas_cumprod = torch.cumprod(1 - betas, dim=0)
        previous = torch.cat([torch.ones(1, dtype=torch.float64), alphas_cumprod[:-1]])
        self.betas = betas.float()
        self.alphas_cumprod = alphas_cumprod.float()
        self.alphas_cumprod_previous = previous.float()
        self.posterior_variance = (betas * (1 - previous) / (1 - alphas_cumprod)).float()
        self.posterior_x0 = (betas * previous.sqrt() / (1 - alphas_cumprod)).float()
        self.posterior_xt = ((1 - previous) * (1 - betas).sqrt() / (1 - alphas_cumprod)).float()

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, timesteps: torch.Tensor) -> torch.Tensor:
        """Return x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise, timesteps (B,) in [0, T)."""
        abar = self.alphas_cumprod.to(x0.device)[timesteps].unsqueeze(1)
        return abar.sqrt() * x0 + (1 - abar).sqrt() * noise

    def _x0(self, x_t, eps, t: int):
        abar = float(self.alphas_cumprod[t])
        x0 = (x_t - math.sqrt(1 - abar) * eps) / math.sqrt(abar)
        if self.config.clip_sample > 0:
            x0 = x0.clamp(-self.config.clip_sample, self.config.clip_sample)
        return x0

    def ddpm_step(self, eps: torch.Tensor, t: int, x_t: torch.Tensor, generator=None) -> torch.Tensor:
        """Ancestral step x_t -> x_{t-1} (posterior mean from the clipped x0 estimate, plus noise)."""
        x0 = self._x0(x_t, eps, t)
        mean = float(self.posterior_x0[t]) * x0 + float(self.posterior_xt[t]) * x_t
        if t == 0:
            return mean
        noise = torch.randn(x_t.shape, generator=generator, dtype=x_t.dtype).to(x_t.device)
        return mean + math.sqrt(float(self.posterior_variance[t])) * noise

    def ddim_timesteps(self, n_sampling_steps: int) -> list:
        """Evenly spaced timesteps T-1 ... 0 for a DDIM run of ``n_sampling_steps``."""
        n = max(1, min(int(n_sampling_steps), self.n_steps))
        return sorted({int(round(v)) for v in torch.linspace(0, self.n_steps - 1, n).tolist()}, reverse=True)

    def predict_x0(self, x_t: torch.Tensor, eps: torch.Tensor, t: int) -> torch.Tensor:
        """Return the clean-sample estimate x0_hat of x_t from the predicted noise (clipped as the steps)."""
        return self._x0(x_t, eps, t)

    def ddim_step(self, eps: torch.Tensor, t: int, t_previous: int, x_t: torch.Tensor) -> torch.Tensor:
        """Deterministic DDIM step (eta = 0) from t to t_previous (-1: the final x0)."""
        return self.ddim_step_from_x0(self._x0(x_t, eps, t), t, t_previous, x_t)

    def ddim_step_from_x0(self, x0: torch.Tensor, t: int, t_previous: int, x_t: torch.Tensor) -> torch.Tensor:
        """DDIM step from t to t_previous given the clean-sample estimate x0 (guidance edits it first)."""
        if t_previous < 0:
            return x0
        abar, abar_previous = float(self.alphas_cumprod[t]), float(self.alphas_cumprod[t_previous])
        eps = (x_t - math.sqrt(abar) * x0) / math.sqrt(1 - abar)
        return math.sqrt(abar_previous) * x0 + math.sqrt(1 - abar_previous) * eps
