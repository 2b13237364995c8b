"""Annealed grasp optimization (DexGraspNet's schedule over the DFC energy), batched and seeded.

Each step proposes ``config - s * grad / sqrt(v)`` (RMSProp-normalized: ``v`` is a running mean over the
batch of squared gradients, ``s`` the decayed step size) and resamples each contact index with probability
``switch_probability``; a proposal is accepted with the Metropolis rule ``u < exp((E - E') / T)`` at the
annealed temperature ``T``, otherwise the candidate keeps its configuration, contacts and gradient.
"""
from dataclasses import dataclass
from functools import lru_cache
import time

import torch

from .config import SynthesisConfig
from .energy import EnergyTerms, GraspEnergy
from .initialization import initial_configs
from .object_field import ObjectField


@dataclass
class OptimizationResult:
    """Final configurations (B, 6 + dof), contact indices (B, n), energy terms and run statistics."""

    config: torch.Tensor
    contact_index: torch.Tensor
    energy: EnergyTerms
    initial_energy: torch.Tensor
    energy_history: torch.Tensor     # (n_steps + 1,) mean total energy
    acceptance_rate: float
    seconds: float


def _energy_and_grad(energy: GraspEnergy, config: torch.Tensor, contact_index: torch.Tensor):
    config = config.detach().requires_grad_(True)
    terms = energy(config, contact_index)
    grad, = torch.autograd.grad(terms.total.sum(), config)
    detached = EnergyTerms(**{key: value.detach() for key, value in terms.__dict__.items()})
    return detached, grad


def cpp_compiler() -> str | None:
    """Return the C++ compiler inductor would build with, None when there is none."""
    try:
        from torch._inductor.cpp_builder import get_cpp_compiler
        return get_cpp_compiler()
    except Exception:            # inductor raises its own error types when no compiler is found
        return None


@lru_cache(maxsize=1)
def compiled_energy_and_grad():
    """Return ``_energy_and_grad`` through ``torch.compile`` (inductor; needs a C++ compiler).

    One graph per hand and grasp mode (the shapes), built once per process; inductor caches the generated
    code on disk, so later processes build faster. The compiled kernels add and multiply in another order,
    so a shard made with them is not bit-identical to the eager one (both are deterministic per seed).
    """
    import torch._dynamo
    torch._dynamo.config.recompile_limit = max(torch._dynamo.config.recompile_limit, 32)  # 5 hands, 2 modes
    return torch.compile(_energy_and_grad, dynamic=False)


def optimize_grasps(hand_model, object_field: ObjectField, config: SynthesisConfig = SynthesisConfig(),
                    seed: int = 0, batch_size: int | None = None, progress=None,
                    compiled: bool = False) -> OptimizationResult:
    """Run the annealing for one hand on one object; the same seed gives the same result (one thread).

    ``compiled``: evaluate the energy and its gradient with ``compiled_energy_and_grad`` (faster on CPU).
    """
    started = time.perf_counter()
    energy_and_grad = compiled_energy_and_grad() if compiled else _energy_and_grad
    batch = batch_size or config.batch_size
    generator = torch.Generator().manual_seed(seed)
    energy = GraspEnergy(hand_model, object_field, config)
    state = initial_configs(hand_model, object_field, batch, generator, config.init, config.grasp_mode,
                            config.init_straddle_depth_m, config.init_straddle_oversample)
    contact_index = torch.randint(0, energy.n_candidates, (batch, config.n_contacts), generator=generator)
    terms, grad = energy_and_grad(energy, state, contact_index)
    initial = terms.total.clone()
    anneal = config.anneal
    ema = torch.zeros(state.shape[1], dtype=state.dtype)
    history = [float(terms.total.mean())]
    accepted = 0
    for step in range(1, anneal.n_steps + 1):
        step_size = anneal.step_size * anneal.temperature_decay ** (step // anneal.step_size_period)
        ema = anneal.rmsprop_mu * (grad ** 2).mean(dim=0) + (1 - anneal.rmsprop_mu) * ema
        proposal = state - step_size * grad / (ema.sqrt() + 1e-6)
        switch = torch.rand(contact_index.shape, generator=generator) < anneal.switch_probability
        resampled = torch.randint(0, energy.n_candidates, contact_index.shape, generator=generator)
        proposal_index = torch.where(switch, resampled, contact_index)
        new_terms, new_grad = energy_and_grad(energy, proposal, proposal_index)
        cooling = anneal.temperature_decay ** (step // anneal.annealing_period)
        temperature = anneal.starting_temperature * cooling
        u = torch.rand(batch, generator=generator, dtype=state.dtype)
        accept = u < torch.exp((terms.total - new_terms.total) / temperature)
        accepted += int(accept.sum())
        state = torch.where(accept[:, None], proposal.detach(), state)
        grad = torch.where(accept[:, None], new_grad, grad)
        contact_index = torch.where(accept[:, None], proposal_index, contact_index)
        terms = EnergyTerms(**{key: torch.where(accept, getattr(new_terms, key), value)
                               for key, value in terms.__dict__.items()})
        history.append(float(terms.total.mean()))
        if progress is not None:
            progress(step)
    return OptimizationResult(state.detach(), contact_index, terms, initial, torch.tensor(history),
                              accepted / max(1, batch * anneal.n_steps), time.perf_counter() - started)
