"""Checkpoints that alone reproduce inference: weights, config, label set, embeddings, normalization."""
import os
from pathlib import Path

import numpy as np
import torch

from dexgrasp_hands.assets import package_file

from .config import TrainConfig
from .labels import SEEN_LABELS
from .model import OpenAD, RotationEnsemble

FORMAT = 'dexgrasp_affordance/openad-v1'
NORMALIZATION = 'centroid_unit_sphere'   # views.normalize_cloud


class CheckpointError(RuntimeError):
    """A checkpoint file that cannot be used; the message says why."""


def save_checkpoint(path: Path, model: OpenAD, config: TrainConfig, text_cache: dict,
                    extra: dict | None = None):
    """Write atomically (temp file + rename) so a kill mid-write never leaves a broken file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        'format': FORMAT,
        'config': config.to_dict(),
        'labels': list(SEEN_LABELS),
        'normalization': NORMALIZATION,
        'model_state': {k: v.detach().cpu() for k, v in model.state_dict().items()},
        'text_cache': {text: torch.as_tensor(v) for text, v in text_cache.items()},
    }
    payload.update(extra or {})
    temporary = path.with_suffix(path.suffix + '.tmp')
    torch.save(payload, temporary)
    os.replace(temporary, path)


def load_checkpoint(path: Path, device: str = 'cpu', rotations: int = 1) -> tuple:
    """Return (model in eval mode on ``device``, config, labels, text cache, raw payload).

    ``rotations`` > 1 wraps the network in a ``RotationEnsemble`` of that many fixed rotations.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'checkpoint {path} does not exist')
    try:
        payload = torch.load(path, map_location='cpu', weights_only=False)
    except Exception as error:  # torch raises many types for a corrupt file
        raise CheckpointError(f'checkpoint {path} cannot be read: {error}') from error
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(f'{path} is not a {FORMAT} checkpoint')
    config = TrainConfig.from_dict(payload['config'])
    model = OpenAD(config.model)
    try:
        model.load_state_dict(payload['model_state'])
    except RuntimeError as error:  # weights of another network layout
        raise CheckpointError(f'checkpoint {path} does not fit this network version: {error}') from error
    if rotations > 1:
        model = RotationEnsemble(model, rotations)
    model.to(device).eval()
    cache = {text: np.asarray(v, dtype=np.float32) for text, v in payload.get('text_cache', {}).items()}
    return model, config, list(payload['labels']), cache, payload


def default_checkpoint() -> Path:
    """Return the shipped checkpoint: installed share/ first, else the source tree."""
    return package_file('dexgrasp_affordance', 'checkpoints/openad_minilm.pt',
                        Path(__file__).resolve().parents[1])
