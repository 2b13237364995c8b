"""Collision guidance (issue 30): push sampled grasps out of the object cloud, in and after DDIM sampling.

The penetration energy of a grasp h = (t', theta) in the grasp frame (the base rotation is the identity
there, ``policy``) is over the posed hand surface points p_i (``HandModel.surface_cloud``, differentiable
FK): each point's nearest object point q_i with outward normal n_i gives the signed distance
s_i = n_i . (p_i - q_i) (point-to-plane), and a point is inside when it lies behind that plane:

    E(h) = 1/2 sum_i r_i^2,   r_i = max(0, margin - s_i).

One **step** is a Gauss-Newton (block Cauchy) step on E with the nearest points held fixed: the gradient
of E is split into its translation and joint parts, and the lengths along the two are the exact minimiser
of the linearised residuals (the translation moves every point rigidly, so its Jacobian is n_i itself; the
joint part's comes from one forward difference of the FK). So a step means the same for a 2-finger gripper
and a 24-joint hand; its lengths are capped (``max_translation_m``, ``max_joint_rad``) and scaled by
``scale``. A grasp with no point behind the surface (all r_i = 0) has zero gradient and does not move.

Where it acts (``GuidanceConfig.mode``):

* ``guided``: in the last ``last_steps`` DDIM steps the predicted clean sample x0_hat is denormalized,
  moved by one step and normalized again before the DDIM update uses it (x0 guidance, the network is not
  differentiated);
* ``refine``: ``refine_steps`` full steps on the final grasp;
* ``guided+refine``: both; ``none``: the unguided sampler.

The object normals come from ``dexgrasp_hands.objects.estimate_normals`` on the cloud the sampler feeds
the network (the request carries none), so the node and the evaluation see the same thing.
"""
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree
import torch

GUIDANCE_MODES = ('none', 'guided', 'refine', 'guided+refine')
MOVED_PARTS = ('both', 'translation', 'joints')     # what a step may change
_FORWARD_DIFFERENCE = 1e-3   # radians along the unit joint direction; FK is smooth well beyond this


class GuidanceConfigError(ValueError):
    """A guidance setting out of range; the message names it and what it accepts."""


@dataclass(frozen=True)
class GuidanceConfig:
    """How collision guidance runs; ``GuidanceConfig()`` is the unguided sampler."""

    mode: str = 'none'               # one of GUIDANCE_MODES
    last_steps: int = 3              # K: the last K DDIM steps get their x0 estimate corrected ('guided')
    scale: float = 1.0               # fraction of the Gauss-Newton step applied per guided DDIM step
    refine_steps: int = 3            # full steps on the final grasp ('refine')
    margin_m: float = 0.0            # hand points are pushed to this distance in front of the surface
    max_translation_m: float = 0.01  # cap on one step's translation
    max_joint_rad: float = 0.2       # cap on one step's joint change (Euclidean norm over the joints)
    moves: str = 'translation'       # one of MOVED_PARTS: the wrist translation, the joints, or both

    def __post_init__(self):
        """Refuse settings out of range, naming the setting."""
        if self.mode not in GUIDANCE_MODES:
            raise GuidanceConfigError(f'guidance mode {self.mode!r}; expected one of {list(GUIDANCE_MODES)}')
        if self.moves not in MOVED_PARTS:
            raise GuidanceConfigError(f'guidance moves {self.moves!r}; expected one of {list(MOVED_PARTS)}')
        checks = (('last_steps', self.last_steps >= 1, 'at least 1'),
                  ('scale', 0.0 < self.scale <= 2.0, 'in (0, 2]'),
                  ('refine_steps', self.refine_steps >= 1, 'at least 1'),
                  ('margin_m', 0.0 <= self.margin_m <= 0.01, 'in [0, 0.01]'),
                  ('max_translation_m', 0.0 < self.max_translation_m <= 0.05, 'in (0, 0.05]'),
                  ('max_joint_rad', 0.0 < self.max_joint_rad <= 1.0, 'in (0, 1]'))
        for name, ok, expected in checks:
            if not ok:
                raise GuidanceConfigError(f'guidance {name} is {getattr(self, name)!r}; expected {expected}')

    @property
    def guides_steps(self) -> bool:
        """True when the last DDIM steps are guided."""
        return self.mode in ('guided', 'guided+refine')

    @property
    def refines(self) -> bool:
        """True when the final grasp is refined."""
        return self.mode in ('refine', 'guided+refine')

    @property
    def active(self) -> bool:
        """True unless this is the unguided sampler."""
        return self.mode != 'none'

    def as_dict(self) -> dict:
        """Return the settings as a plain dict (for reports)."""
        return asdict(self)


UNGUIDED = GuidanceConfig()
# What sampler_node and sample_grasps use unless told otherwise: unguided, with the guided modes' measured
# best settings ready for `guidance:=guided+refine`. Guidance helps EZGripper and Allegro but costs
# ShadowHand and Robotiq-3F 7-11 points of success, Barrett's sign changes with the seed, and the graph's
# functional, speed and reliability figures were all measured unguided (docs/results.md).
DEFAULT_GUIDANCE = UNGUIDED


def add_guidance_arguments(parser, default: GuidanceConfig) -> None:
    """Add the collision-guidance options of a GuidanceConfig to an argparse parser, ``default``'s values."""
    parser.add_argument('--guidance', default=default.mode, choices=GUIDANCE_MODES,
                        help='collision guidance: none (the plain sampler), guided (the last DDIM steps), '
                             f'refine (steps on the final grasp), guided+refine (default {default.mode})')
    parser.add_argument('--guidance-steps', type=int, default=default.last_steps,
                        help='K: the last K DDIM steps are guided')
    parser.add_argument('--guidance-scale', type=float, default=default.scale,
                        help='fraction of the penetration step applied per guided DDIM step')
    parser.add_argument('--refine-steps', type=int, default=default.refine_steps,
                        help='penetration steps on the final grasp (refine modes)')
    parser.add_argument('--guidance-margin-mm', type=float, default=1000 * default.margin_m,
                        help='hand points are pushed this far in front of the object surface')
    parser.add_argument('--guidance-moves', default=default.moves, choices=MOVED_PARTS,
                        help='what a step may change: the wrist translation, the joints, or both')


def guidance_from_arguments(args, default: GuidanceConfig = UNGUIDED) -> GuidanceConfig:
    """Return the GuidanceConfig of options parsed after ``add_guidance_arguments`` (or raise)."""
    return GuidanceConfig(**{**default.as_dict(), 'mode': args.guidance, 'last_steps': args.guidance_steps,
                             'scale': args.guidance_scale, 'refine_steps': args.refine_steps,
                             'margin_m': args.guidance_margin_mm / 1000, 'moves': args.guidance_moves})


def signed_distance_to_cloud(points: torch.Tensor, object_points: torch.Tensor, object_normals: torch.Tensor,
                             tree: cKDTree | None = None) -> tuple:
    """Point-to-plane signed distance (B, P) of points (B, P, 3) to one cloud (N, 3) with outward normals.

    Returns (distance, nearest object points (B, P, 3), their normals (B, P, 3)); negative distance:
    behind the nearest object point's tangent plane, i.e. inside. Differentiable in ``points``; the
    nearest points come from a k-d tree of the cloud (``tree``, built here when not given).
    """
    tree = tree if tree is not None else cKDTree(object_points.detach().cpu().numpy().astype(np.float64))
    queries = points.detach().cpu().numpy().reshape(-1, 3).astype(np.float64)
    nearest = torch.as_tensor(tree.query(queries)[1], device=points.device).view(points.shape[:2])
    nearest_points, nearest_normals = object_points[nearest], object_normals[nearest]
    return ((points - nearest_points) * nearest_normals).sum(-1), nearest_points, nearest_normals


class PenetrationGuidance:
    """Penetration steps for one hand on one object cloud, for poses h in each sample's grasp frame.

    ``hand_model``: a ``dexgrasp_hands.hand_model.HandModel``; ``object_points`` and ``object_normals``
    (N, 3): the cloud in the object frame with outward unit normals; ``rotation`` (B, 3, 3): each sample's
    base rotation R (the grasp frame is the object frame rotated by R; None: the identity). The hand
    points are moved into the object frame (R p), so one k-d tree of the cloud serves every sample.
    """

    def __init__(self, hand_model, object_points: torch.Tensor, object_normals: torch.Tensor,
                 config: GuidanceConfig, rotation: torch.Tensor | None = None):
        """Keep the cloud in the hand model's dtype and build its k-d tree."""
        self.model = hand_model
        self.config = config
        as_model = dict(device=hand_model.device, dtype=hand_model.dtype)
        self.object_points = torch.as_tensor(object_points).detach().to(**as_model).reshape(-1, 3)
        self.object_normals = torch.as_tensor(object_normals).detach().to(**as_model).reshape(-1, 3)
        if self.object_normals.shape != self.object_points.shape:
            raise ValueError(f'object_normals has shape {tuple(self.object_normals.shape)}; expected '
                             f'{tuple(self.object_points.shape)}, one per object point')
        self.rotation = None if rotation is None else rotation.detach().to(**as_model)
        self.tree = cKDTree(self.object_points.cpu().numpy().astype(np.float64))

    def _points(self, h: torch.Tensor) -> torch.Tensor:
        """Posed hand surface points (B, P, 3) of h in the object frame."""
        points = self.model.surface_cloud(self.model.config_from_canonical_h(h)).points
        return points if self.rotation is None else torch.einsum('bij,bpj->bpi', self.rotation, points)

    def _distance(self, points: torch.Tensor) -> tuple:
        return signed_distance_to_cloud(points, self.object_points, self.object_normals, self.tree)

    def depth(self, h: torch.Tensor) -> torch.Tensor:
        """Deepest hand point behind the object surface (B,), metres (0 when none is)."""
        with torch.no_grad():
            h = h.to(device=self.model.device, dtype=self.model.dtype)
            distance, _, _ = self._distance(self._points(h))
        return (-distance).clamp(min=0).amax(dim=1)

    def energy(self, h: torch.Tensor) -> torch.Tensor:
        """Penetration energy E (B,) of poses h (B, 27) in the grasp frame, differentiable in h."""
        distance, _, _ = self._distance(self._points(h))
        return 0.5 * ((self.config.margin_m - distance).clamp(min=0) ** 2).sum(-1)

    def step(self, h: torch.Tensor, scale: float = 1.0) -> torch.Tensor:
        """Return h (B, 27) after one capped, scaled Gauss-Newton step on E (see the module notes)."""
        model, config = self.model, self.config
        dof = model.dof
        original_dtype = h.dtype
        with torch.enable_grad():
            h = h.detach().to(device=model.device, dtype=model.dtype).requires_grad_(True)
            points = self._points(h)
            distance, _, normals = self._distance(points)
            residual = (config.margin_m - distance).clamp(min=0)                    # (B, P)
            gradient, = torch.autograd.grad(0.5 * (residual ** 2).sum(), h)
        h, points, normals, residual = h.detach(), points.detach(), normals.detach(), residual.detach()
        active = (residual > 0).to(h.dtype)
        moving = active.sum(-1) > 0
        if not moving.any():
            return h.to(original_dtype)
        # unit directions of the descent's two blocks (B, 27): translation and the hand's own joints
        translation_part = torch.zeros_like(gradient)
        if config.moves != 'joints':
            translation_part[:, :3] = -gradient[:, :3]
        joint_part = torch.zeros_like(gradient)
        if config.moves != 'translation':
            joint_part[:, 3:3 + dof] = -gradient[:, 3:3 + dof]
        units = [part / part.norm(dim=1, keepdim=True).clamp(min=1e-12)
                 for part in (translation_part, joint_part)]
        # how fast each active residual falls along each direction: translation rigid (R u in the object
        # frame), joints by one FK difference
        translation_step = units[0][:, :3] if self.rotation is None else \
            torch.einsum('bij,bj->bi', self.rotation, units[0][:, :3])
        falls_translation = (normals * translation_step[:, None]).sum(-1) * active
        if config.moves == 'translation':       # no joint direction: spare the FK of the difference
            falls_joints = torch.zeros_like(falls_translation)
        else:
            with torch.no_grad():
                ahead = self._points(h + _FORWARD_DIFFERENCE * units[1])
            falls_joints = (normals * (ahead - points)).sum(-1) / _FORWARD_DIFFERENCE * active
        falls = torch.stack([falls_translation, falls_joints], dim=-1)              # (B, P, 2)
        falls, residual64 = falls.double(), residual.double()
        gram = torch.einsum('bpi,bpj->bij', falls, falls)
        # a relative ridge: the two directions can be nearly parallel (a finger that only translates)
        ridge = 1e-6 * gram.diagonal(dim1=1, dim2=2).sum(-1) + 1e-12
        gram = gram + ridge[:, None, None] * torch.eye(2, dtype=gram.dtype, device=gram.device)
        target = torch.einsum('bpi,bp->bi', falls, residual64)
        lengths = torch.linalg.solve(gram, target.unsqueeze(-1)).squeeze(-1).clamp(min=0).to(h.dtype)
        lengths = torch.minimum(lengths, lengths.new_tensor([config.max_translation_m, config.max_joint_rad]))
        lengths = lengths * scale * moving.unsqueeze(1).to(lengths.dtype)
        h = h + lengths[:, :1] * units[0] + lengths[:, 1:] * units[1]
        theta = model.clamp_theta(h[:, 3:3 + dof])
        return torch.cat([h[:, :3], theta, h[:, 3 + dof:]], dim=1).to(original_dtype)

    def refine(self, h: torch.Tensor) -> torch.Tensor:
        """Return h after ``refine_steps`` full steps."""
        for _ in range(self.config.refine_steps):
            h = self.step(h)
        return h
