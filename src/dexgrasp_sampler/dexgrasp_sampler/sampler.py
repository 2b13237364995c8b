"""GraspSampler: a checkpoint turned into ``sample(cloud in any frame) -> GraspSet in that frame``.

The input cloud (any size, any frame) is downsampled by farthest-point sampling to the model's cloud
size and centred on its bounding-box centre (the training objects' frame convention); the grasps are
sampled there and moved back by the same offset, so they come out in the input frame. With collision
guidance (``guidance.py``) the normals of that downsampled cloud are estimated
(``dexgrasp_hands.objects.estimate_normals``) and the grasps are pushed out of it in and after the last
DDIM steps.
"""
from dataclasses import dataclass
from pathlib import Path
import time

import numpy as np
import torch

from dexgrasp_hands.assets import package_file
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_specs import hand_spec

from .config import HOLD, KEEP_AWAY
from .guidance import GuidanceConfig, UNGUIDED
from .hand_cloud import hand_model
from .model.pointnet import fps_order
from .policy import SAMPLER_KINDS
from .workspace import load_policy

MAX_GRASPS = 1024


class SampleRequestError(ValueError):
    """A request the sampler refuses; the message says what was expected."""


def default_checkpoint() -> Path:
    """Return the shipped checkpoint: share/dexgrasp_sampler/checkpoints/ when installed, else the source."""
    return package_file('dexgrasp_sampler', 'checkpoints/fullset.pt',
                        Path(__file__).resolve().parents[1])


def torch_seed(seed: int) -> int:
    """Return the 32 bits torch's CPU generator keeps of a 64-bit ``seed``, the high half folded in.

    ``manual_seed`` drops bits above 32, so seeds that differ only there gave the same grasps; folding keeps
    every seed below 2^32 as it was.
    """
    seed = int(seed)
    return (seed ^ (seed >> 32)) & 0xFFFFFFFF


def prepare_cloud(points: np.ndarray, n_points: int, with_index: bool = False):
    """Return (FPS-downsampled cloud (n_points, 3) centred, centre (3,)) of points (N, 3) in any frame.

    ``with_index``: also the indices (n_points,) of the kept points into ``points``.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        raise SampleRequestError('cloud has 0 points; need at least 1')
    if not np.isfinite(points).all():
        raise SampleRequestError('cloud has NaN or inf coordinates')
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    centred = points - centre
    index = fps_order(centred, n_points)
    cloud = centred[index].astype(np.float32)
    return (cloud, centre, index) if with_index else (cloud, centre)


@dataclass
class SampleResult:
    """Grasps in the input frame and how long sampling took."""

    grasps: GraspSet
    elapsed_s: float
    pregrasp_theta: np.ndarray


class GraspSampler:
    """Loads a checkpoint once, then samples grasps for any hand it was trained with."""

    def __init__(self, checkpoint=None, device: str = 'cpu'):
        """Load the checkpoint (EMA weights) on ``device``."""
        self.checkpoint = Path(checkpoint) if checkpoint else default_checkpoint()
        self.device = torch.device(device)
        self.policy, state = load_policy(self.checkpoint, self.device)
        self.config = self.policy.config
        self.data_info = state.get('data', {})
        self.hands = sorted(self.data_info.get('grasps_per_hand', {}).keys())

    def check_request(self, hand: str, num_grasps: int, sampler: str, steps: int) -> str:
        """Return the canonical hand name, or raise SampleRequestError saying what is wrong."""
        try:
            name = hand_spec(hand).name
        except ValueError as error:
            raise SampleRequestError(str(error)) from error
        if self.hands and name not in self.hands:
            raise SampleRequestError(f'checkpoint {self.checkpoint.name} was trained on {self.hands}, '
                                     f'not {name}')
        if not 1 <= int(num_grasps) <= MAX_GRASPS:
            raise SampleRequestError(f'num_grasps is {num_grasps}; expected 1 to {MAX_GRASPS}')
        if sampler not in SAMPLER_KINDS:
            raise SampleRequestError(f'sampler {sampler!r}; expected one of {list(SAMPLER_KINDS)}')
        if sampler == 'ddim' and not 1 <= int(steps) <= self.config.diffusion.n_steps:
            raise SampleRequestError(f'steps is {steps}; expected 1 to T = {self.config.diffusion.n_steps}')
        return name

    def sample(self, points: np.ndarray, hand: str, num_grasps: int, sampler: str = 'ddim', steps: int = 10,
               seed: int | None = None, object_name: str = '', frame_id: str = '',
               cloud_size: int | None = None, guidance: GuidanceConfig = UNGUIDED,
               hold: np.ndarray | None = None, hold_weight: float = 1.0) -> SampleResult:
        """Sample ``num_grasps`` grasps for a cloud (N, 3) in any frame; grasps come back in that frame.

        ``guidance``: collision guidance (``guidance.GuidanceConfig``; default none, the plain sampler).
        ``hold`` (N,) bool: the part of the cloud to hold (a hold-mask checkpoint only: ``HOLD`` there,
        ``KEEP_AWAY`` elsewhere), followed with classifier-free guidance weight ``hold_weight``
        (``policy.RegionGuidance``; 1: none).
        """
        started = time.perf_counter()
        name = self.check_request(hand, num_grasps, sampler, steps)
        if guidance.guides_steps and sampler != 'ddim':
            raise SampleRequestError(f'guidance {guidance.mode!r} guides DDIM steps; sampler is {sampler!r} '
                                     "(use guidance 'refine' or 'none' with ddpm)")
        cloud, centre, index = prepare_cloud(points, cloud_size or self.config.model.object_points, True)
        generator = torch.Generator()
        generator.manual_seed(torch_seed(seed) if seed is not None and seed >= 0 else torch.seed() % 2 ** 32)
        obs = {'object_points': cloud, 'hand': name, 'num_grasps': int(num_grasps), 'sampler': sampler,
               'steps': int(steps), 'generator': generator, 'guidance': guidance}
        if hold is not None:
            obs['object_hold'] = self._hold_region(points, hold, index)
            obs['hold_weight'] = hold_weight
        if guidance.active:
            from dexgrasp_hands.objects import estimate_normals
            obs['object_normals'] = estimate_normals(cloud)
        out = self.policy.predict(obs)
        rotation = out['rotation'].double().cpu().numpy()
        translation = out['translation'].double().cpu().numpy() + centre
        theta = out['theta'].double().cpu()
        pregrasp = hand_model(name).pregrasp_theta(theta.float()).double().numpy()
        grasps = GraspSet(name, rotation, translation, theta.numpy(), object_name, frame_id)
        return SampleResult(grasps, time.perf_counter() - started, pregrasp)

    def _hold_region(self, points, hold, index) -> np.ndarray:
        if not self.config.model.use_hold_mask:
            raise SampleRequestError(f'checkpoint {self.checkpoint.name} has no hold mask; a hold region '
                                     'needs a hold-mask checkpoint (train_sampler --hold-mask)')
        hold = np.asarray(hold, dtype=bool).reshape(-1)
        if len(hold) != len(np.asarray(points).reshape(-1, 3)):
            raise SampleRequestError(f'hold mask has {len(hold)} entries for {len(points)} points')
        kept = hold[index]
        if not kept.any():
            raise SampleRequestError('hold mask is empty on the downsampled cloud; need at least one point')
        return np.where(kept, HOLD, KEEP_AWAY).astype(np.float32)
