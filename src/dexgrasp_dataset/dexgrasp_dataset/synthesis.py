"""One shard of the dataset: optimize a batch for (hand, object, seed), measure, pre-filter, validate."""
from functools import lru_cache
import zlib

import numpy as np
import torch

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.objects import multidex_split

from .config import SynthesisConfig
from .object_field import ObjectField
from .optimizer import optimize_grasps, OptimizationResult
from .validation import validate, validator_settings


@lru_cache(maxsize=8)
def cached_hand_model(hand: str, n_surface_points: int):
    """Build a HandModel once per process (URDF, surface and SDF grids take ~2 s)."""
    from dexgrasp_hands.hand_model import HandModel
    return HandModel(hand, n_surface_points=n_surface_points)


@lru_cache(maxsize=4)
def cached_object_field(name: str, n_points: int, n_penetration_points: int, grid: int) -> ObjectField:
    """Build an object's field once per process."""
    return ObjectField.load(name, n_points=n_points, n_penetration_points=n_penetration_points, grid=grid)


def shard_seed(hand: str, object_name: str, seed: int, grasp_mode: str = 'flexion') -> int:
    """Return a stable per-shard seed (crc32 of the names), so shards differ but each is reproducible."""
    names = f'{hand}|{object_name}' + ('' if grasp_mode == 'flexion' else f'|{grasp_mode}')
    return (zlib.crc32(names.encode()) + 1_000_003 * seed) % (2 ** 31 - 1)


def object_split(object_name: str) -> str:
    """Return 'train', 'test' or 'other' for a MultiDex object name."""
    split = multidex_split()
    return 'train' if object_name in split['train'] else 'test' if object_name in split['test'] else 'other'


def penetration_depth(hand_model, object_field: ObjectField, config: torch.Tensor) -> torch.Tensor:
    """Deepest overlap (B,) of hand and object, metres (``HandModel.penetration_depth`` on the field)."""
    return hand_model.penetration_depth(config, object_field.sdf, object_field.points.unsqueeze(0))


def result_to_grasps(hand_model, object_field: ObjectField, result: OptimizationResult,
                     config: SynthesisConfig) -> GraspSet:
    """Turn an optimization result into a GraspSet with energies, contact distances and penetration."""
    with torch.no_grad():
        rotation, translation, theta = hand_model.pose_from_config(result.config)
        theta = hand_model.clamp_theta(theta)
        clamped = hand_model.config_from_pose(rotation, translation, theta)
        contacts = hand_model.contact_candidates(clamped, config.grasp_mode)
        contacts = torch.gather(contacts, 1, result.contact_index.unsqueeze(-1).expand(-1, -1, 3))
        contact_distance = object_field.nearest(contacts)[0].amax(dim=1)
        penetration = penetration_depth(hand_model, object_field, clamped)
    candidate_ok = ((contact_distance < config.max_contact_distance_m)
                    & (penetration < config.max_penetration_m)).numpy()
    extras = {'energy_' + key: value.astype(np.float32) for key, value in result.energy.as_numpy().items()
              if key != 'total'}
    extras.update(energy=result.energy.total.numpy().astype(np.float32),
                  contact_index=result.contact_index.numpy().astype(np.int16),
                  contact_distance_m=contact_distance.numpy().astype(np.float32),
                  penetration_m=penetration.numpy().astype(np.float32), candidate_ok=candidate_ok)
    return GraspSet(hand_model.name, rotation.numpy(), translation.numpy(), theta.numpy(), object_field.name,
                    'object', extras)


def synthesize_shard(hand: str, object_name: str, seed: int, config: SynthesisConfig, validator=None,
                     compiled: bool = False):
    """Optimize, measure and validate one shard; return (GraspSet, metadata dict).

    ``compiled``: run the energy through ``torch.compile`` (``optimizer.compiled_energy_and_grad``); the
    metadata then says ``torch_compile: true``, since such a shard is reproduced only that way.
    """
    torch.set_num_threads(1)
    hand_model = cached_hand_model(hand, 1024)
    field = cached_object_field(object_name, config.n_object_points, config.n_object_penetration_points,
                                config.object_sdf_grid)
    result = optimize_grasps(hand_model, field, config,
                             seed=shard_seed(hand_model.name, object_name, seed, config.grasp_mode),
                             compiled=compiled)
    grasps = validate(result_to_grasps(hand_model, field, result, config), object_name, validator)
    validated = bool(len(grasps)) and bool(grasps.extras['physics_validated'].all())
    metadata = {
        'hand': hand_model.name, 'object': object_name, 'split': object_split(object_name), 'seed': seed,
        'grasp_mode': config.grasp_mode,
        'n_tried': len(grasps), 'n_candidate_ok': int(grasps.extras['candidate_ok'].sum()),
        'validated': validated, 'n_valid': int(grasps.extras['valid'].sum()) if validated else None,
        'seconds': round(result.seconds, 2), 'acceptance_rate': round(result.acceptance_rate, 3),
        'mean_energy_initial': float(result.initial_energy.mean()),
        'mean_energy_final': float(result.energy.total.mean()),
        'config_tag': config.tag(), 'config': config.to_dict(),
        'physics': validator_settings() if validated else None,
    }
    if compiled:
        metadata['torch_compile'] = True
    return grasps, metadata
