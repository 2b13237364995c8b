"""The Physics Discriminator as a library: prepare an object once, then refine, test and measure grasps.

Usage::

    validator = PhysicsValidator(PhysicsParams(protocol='paper'), workers=2)
    target = validator.prepare_object(mesh=load_object('contactdb+mug').mesh)     # or cloud=points
    result = validator.validate(grasps, target)       # GraspSet, refined, with extras filled

Any frame: an object far from its frame's origin (a robot's base or map frame) is moved next to it by whole
metres before anything is built (``frame_offset``), the grasps with it, and the results move back: objects
at 0, 2, 5 or 100 m get the same verdicts, and one within 0.5 m of the origin is used exactly as given.
"""
from collections import OrderedDict
from dataclasses import dataclass, field, replace
import hashlib
import time

import numpy as np
import torch
import trimesh

from dexgrasp_hands.cloud_msgs import DEFAULT_CHECK, extent_problem
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.objects import load_object

from .cloud_models import check_model, cloud_collision_model, DEFAULT_COLLISION_MODEL
from .collision import CoacdSettings, convex_pieces, mesh_hash
from .object_geometry import ObjectGeometry
from .params import PhysicsParams
from .pieces import ConvexPieces
from .reconstruction import check_cloud
from .refinement import refine_grasps
from .workers import SimulationPool

HAND_SURFACE_POINTS = 1024      # for refinement and penetration (HandModel's default sampling)


NEAR_SURFACE_M = 0.01          # hand points farther out than this cannot be inside the object
MAX_JOINT_RAD = 2 * np.pi       # no hand joint turns further: a larger angle is degrees or garbage
OBJECT_LIMITS = DEFAULT_CHECK   # the object size limits every node shares
MAX_GRASPS_PER_REQUEST = 1024  # = the selector's max_candidates and the sampler's MAX_GRASPS (minutes of CPU)
STOP_CHECK_GRASPS = 256         # grasps refined or measured between two looks at the caller's stop check
# Prepared objects kept in memory (a robot sends the same cloud with every batch of a plan, and plans the same
# object again): each holds a mesh, its distance queries and convex pieces, a few MB.
DEFAULT_OBJECT_CACHE_SIZE = 16
# A request's mesh and cloud are one object in one frame: their bounding boxes may be this far apart (a
# single view's box lies inside the mesh's; a cloud with noise and outliers pokes out of it a little).
MAX_MESH_CLOUD_GAP_M = 0.05


class GraspInputError(ValueError):
    """Grasps that cannot be validated (wrong joint count, NaN, no grasps); the message says why."""


class ValidationStopped(RuntimeError):
    """A validation stopped before its end because its ``stop`` check gave a reason (caller gone, cancel)."""


class ObjectInputError(GraspInputError):
    """An object mesh that cannot be one in metres (the limits of ``dexgrasp_hands.cloud_msgs``)."""


@dataclass
class PreparedObject:
    """An object ready for validation: its mesh, exact geometry queries and convex pieces."""

    mesh: trimesh.Trimesh
    geometry: ObjectGeometry
    pieces: ConvexPieces
    reconstruction: str          # '' when the mesh was given, else the reconstruction method
    origin_m: np.ndarray = field(default_factory=lambda: np.zeros(3))   # where mesh's origin is, input frame


class ObjectCache:
    """The prepared objects by key, at most ``size``, the least recently used dropped first; counts hits."""

    def __init__(self, size: int = DEFAULT_OBJECT_CACHE_SIZE):
        """Start empty; ``size`` 0 keeps nothing (every request prepares its object again)."""
        self.size = int(size)
        self.hits = 0
        self.misses = 0
        self._entries = OrderedDict()

    def get(self, key: str, make) -> 'PreparedObject':
        """Return the entry of ``key``, made by ``make()`` (and kept) when it is not there."""
        if key in self._entries:
            self.hits += 1
            self._entries.move_to_end(key)
            return self._entries[key]
        self.misses += 1
        value = make()
        self._entries[key] = value
        self.resize(self.size)
        return value

    def resize(self, size: int) -> None:
        """Keep at most ``size`` entries from now on, dropping the least recently used."""
        self.size = int(size)
        while len(self._entries) > self.size:
            self._entries.popitem(last=False)

    def __len__(self) -> int:
        """Return how many objects are kept."""
        return len(self._entries)


@dataclass
class ValidationDetails:
    """What the verdicts came from, per grasp, for plots and debugging."""

    initial_config: np.ndarray   # (N, 6 + dof)
    refined_config: np.ndarray
    settled_config: np.ndarray
    trajectories: list           # per grasp (6, steps + 1, 3) or None
    elapsed_s: float


class PhysicsValidator:
    """Refinement + six-direction test + penetration depth, with cached hand models, objects and scenes."""

    def __init__(self, params: PhysicsParams = PhysicsParams(), workers: int | None = None, cache_dir=None,
                 coacd: CoacdSettings = CoacdSettings(), collision_model: str = DEFAULT_COLLISION_MODEL,
                 max_grasps: int = MAX_GRASPS_PER_REQUEST,
                 object_cache_size: int = DEFAULT_OBJECT_CACHE_SIZE):
        """Keep the settings; hand models, objects and worker processes are made when first needed.

        ``collision_model``: how a cloud becomes a collision model (``cloud_models.COLLISION_MODELS``);
        ``max_grasps``: more grasps in one ``validate`` call are refused (GraspInputError) before any work;
        ``object_cache_size``: prepared objects kept in memory (``ObjectCache``; the CoACD pieces are also
        cached on disk in ``cache_dir``).
        """
        self.params = params
        self.max_grasps = int(max_grasps)
        self.collision_model = check_model(collision_model)
        self.cache_dir = cache_dir
        self.coacd = coacd
        self.pool = SimulationPool(workers)
        self._hands = {}
        self.objects = ObjectCache(object_cache_size)

    def close(self) -> None:
        """Stop the worker processes."""
        self.pool.close()

    def hand_model(self, hand) -> HandModel:
        """Return the cached HandModel of a hand (name or class id)."""
        if hand not in self._hands:
            self._hands[hand] = HandModel(hand, n_surface_points=HAND_SURFACE_POINTS)
        return self._hands[hand]

    def prepare_object(self, mesh: trimesh.Trimesh | None = None, cloud: np.ndarray | None = None,
                       viewpoint=None, collision_model: str | None = None) -> PreparedObject:
        """Decompose ``mesh`` (or a collision model of ``cloud``), kept in ``self.objects``.

        The key is the content: the mesh's vertices and faces, or the cloud's points with the collision model
        and viewpoint, and the CoACD settings; a second request on the same object reconstructs and decomposes
        nothing and gets the very same object (the same verdicts).
        ``viewpoint``: the camera position of a single-view ``cloud`` in its frame (None: a full cloud);
        ``collision_model``: default ``self.collision_model``.
        Raises ReconstructionError for an unusable cloud, DecompositionError for an unusable mesh.
        """
        if mesh is None and cloud is None:
            raise ValueError('give an object mesh or a cloud to reconstruct one from')
        if mesh is None:
            cloud = check_cloud(cloud)
        else:
            _check_mesh_units(mesh)
        offset = frame_offset(mesh.vertices if mesh is not None else cloud)
        if offset.any():                        # everything below is built next to the origin
            if mesh is not None:
                mesh = mesh.copy()
                mesh.apply_translation(-offset)
            else:
                cloud = cloud - offset
                viewpoint = None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64) - offset
        if mesh is None:
            model = check_model(collision_model or self.collision_model)
            key = self._cloud_key(cloud, model, viewpoint)
            prepared = self.objects.get(key, lambda: self._prepare_cloud(cloud, model, viewpoint))
        else:
            prepared = self.objects.get(f'mesh:{mesh_hash(mesh, self.coacd)}',
                                        lambda: self._prepared(mesh, None, ''))
        return replace(prepared, origin_m=offset) if offset.any() else prepared

    def _cloud_key(self, cloud: np.ndarray, model: str, viewpoint) -> str:
        digest = hashlib.sha256(np.ascontiguousarray(cloud, dtype=np.float64).tobytes())
        view = None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64).tolist()
        digest.update(repr((model, view, self.coacd)).encode())
        return f'cloud:{digest.hexdigest()}'

    def _prepare_cloud(self, cloud: np.ndarray, model: str, viewpoint) -> PreparedObject:
        built = cloud_collision_model(cloud, model, viewpoint)
        return self._prepared(built.mesh, built.pieces, f'{model}:{built.method}')

    def _prepared(self, mesh: trimesh.Trimesh, pieces: ConvexPieces | None, reconstruction: str):
        if pieces is None:          # a given mesh, or a model that leaves the cutting to CoACD
            pieces = convex_pieces(mesh, self.cache_dir, self.coacd)
        return PreparedObject(mesh, ObjectGeometry(mesh), pieces, reconstruction)

    def validate(self, grasps: GraspSet, target: PreparedObject, record_trajectories: bool = False,
                 params: PhysicsParams | None = None, stop=None) -> tuple:
        """Return (refined GraspSet with the verdicts in extras, ValidationDetails).

        ``stop()`` returns why to give up (the caller's deadline passed, it cancelled) or None; it is asked
        every STOP_CHECK_GRASPS grasps of the refinement and penetration passes and every 0.1 s while the
        workers simulate, and a reason raises ValidationStopped: simulation chunks not yet started are
        dropped, so the next request need not wait for them.
        """
        params = params or self.params
        started = time.perf_counter()
        if len(grasps) > self.max_grasps:
            raise GraspInputError(f'{len(grasps)} grasps in one request; at most {self.max_grasps} '
                                  '(split the request, or raise max_grasps)')
        stop = stop or (lambda: None)
        _stop_if(stop)
        origin = np.asarray(target.origin_m, dtype=np.float64)
        grasps = _moved(grasps, -origin)             # into the prepared object's frame
        hand_model = self.hand_model(grasps.hand)
        config = _initial_config(hand_model, grasps)
        refined = config
        if params.refinement.enabled:
            refined = _in_parts(lambda part: refine_grasps(hand_model, part, target.geometry,
                                                           params.refinement).config, config, stop)
        _stop_if(stop)
        pending = self.pool.submit(hand_model.name, hand_model.joint_names, target.pieces, params, config,
                                   refined, record_trajectories)
        # The paper's collision depth is that of the refined grasp (which includes the refinement's
        # deliberate squeeze of press_depth_m); where the controller actually holds it is kept beside it.
        # Measured while the workers simulate: this process would otherwise only wait.
        measure = lambda part: penetration_depth(hand_model, part, target.geometry)  # noqa: E731
        try:
            penetration = _in_parts(measure, refined, stop)
        except ValidationStopped:
            pending.cancel()
            raise
        outcomes = pending.result(stop)
        if outcomes is None:
            _stop_if(stop)
        settled = np.stack([o.settled_config for o in outcomes])
        result = _result_set(grasps, refined, outcomes, penetration, params)
        result.extras['settled_penetration_m'] = _in_parts(measure, settled, stop)
        configs = [_moved_config(c, origin) for c in (config, refined, settled)]
        details = ValidationDetails(*configs, [o.trajectory_m for o in outcomes],
                                    time.perf_counter() - started)
        return _moved(result, origin), details


def _in_parts(function, config: np.ndarray, stop) -> np.ndarray:
    """Return ``function(config)`` computed STOP_CHECK_GRASPS rows at a time, asking ``stop`` before each.

    Every row is computed on its own (the refinement and the penetration are per grasp), so the parts give
    the same bits as one batch (checked on 1024 Allegro grasps); a stop waits for one part, not the batch
    (1024 grasps: 14 s of refinement and 5 s of penetration on the loaded 2-core machine).
    """
    parts = []
    for start in range(0, len(config), STOP_CHECK_GRASPS):
        _stop_if(stop)
        parts.append(np.asarray(function(config[start:start + STOP_CHECK_GRASPS])))
    return np.concatenate(parts) if parts else np.asarray(function(config))


def _stop_if(stop) -> None:
    reason = stop()
    if reason:
        raise ValidationStopped(reason)


def _check_mesh_units(mesh: trimesh.Trimesh) -> None:
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if len(vertices) == 0 or not np.isfinite(vertices).all():
        raise ObjectInputError(f'mesh has {len(vertices)} vertices, some not finite; need a finite mesh')
    problem = extent_problem(vertices, OBJECT_LIMITS, 'mesh', 'vertices in millimetres? send metres')
    if problem:
        raise ObjectInputError(problem)


def check_mesh_near_cloud(mesh: trimesh.Trimesh, cloud: np.ndarray) -> None:
    """Refuse a mesh whose bounding box lies more than ``MAX_MESH_CLOUD_GAP_M`` from the cloud's.

    A mesh that cannot be one in metres is refused for that first (the likelier mistake).
    """
    _check_mesh_units(mesh)
    cloud = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
    low, high = np.asarray(mesh.bounds[0]), np.asarray(mesh.bounds[1])
    gap = np.maximum(0.0, np.maximum(low - cloud.max(axis=0), cloud.min(axis=0) - high))
    distance = float(np.linalg.norm(gap))
    if distance > MAX_MESH_CLOUD_GAP_M:
        raise ObjectInputError(f'the mesh lies {distance:.3g} m from the cloud (between their bounding '
                               f'boxes; at most {MAX_MESH_CLOUD_GAP_M} m): send the mesh of this object, in '
                               "the cloud's frame")


def frame_offset(points: np.ndarray) -> np.ndarray:
    """Whole metres (3,) to subtract from an object's coordinates to bring it next to the origin.

    Its bounding-box centre rounded to the metre: 0 for an object within 0.5 m of the origin (used exactly as
    given, so its decomposition cache and verdicts stay what they were), and an exact shift otherwise.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.round((points.min(axis=0) + points.max(axis=0)) / 2) + 0.0


def _moved(grasps: GraspSet, offset: np.ndarray) -> GraspSet:
    if not offset.any():
        return grasps
    return GraspSet(grasps.hand, grasps.rotation, np.asarray(grasps.translation, dtype=np.float64) + offset,
                    grasps.theta, grasps.object_name, grasps.frame_id, dict(grasps.extras))


def _moved_config(config: np.ndarray, offset: np.ndarray) -> np.ndarray:
    if not offset.any():
        return config
    config = np.array(config, dtype=np.float64)
    config[:, :3] += offset
    return config


def _initial_config(hand_model: HandModel, grasps: GraspSet) -> np.ndarray:
    if len(grasps) == 0:
        raise GraspInputError('no grasps to validate')
    if grasps.theta.shape[1] != hand_model.dof:
        raise GraspInputError(f'{hand_model.name} grasps need {hand_model.dof} joint angles '
                              f'({", ".join(hand_model.joint_names)}); got {grasps.theta.shape[1]}')
    values = np.concatenate([grasps.rotation.reshape(len(grasps), -1), grasps.translation, grasps.theta],
                            axis=1)
    if not np.isfinite(values).all():
        raise GraspInputError('grasps have NaN or inf values')
    if np.abs(grasps.translation).max() > 10.0:
        raise GraspInputError(f'a grasp lies {np.abs(grasps.translation).max():.1f} m from the object; '
                              'expected poses in the object frame within 10 m')
    if np.abs(grasps.theta).max() > MAX_JOINT_RAD:
        raise GraspInputError(f'a joint angle is {np.abs(grasps.theta).max():.3g} rad; expected radians '
                              f'within {MAX_JOINT_RAD:.2f} of zero (degrees?)')
    rotation, translation, theta = (torch.as_tensor(v, dtype=hand_model.dtype)
                                    for v in (grasps.rotation, grasps.translation, grasps.theta))
    config = hand_model.config_from_pose(rotation, translation, theta)
    config = config.numpy().astype(np.float64)
    config[:, :3] = grasps.translation            # keep full precision where no conversion is needed
    config[:, 6:] = grasps.theta
    return config


def penetration_depth(hand_model: HandModel, config: np.ndarray, geometry: ObjectGeometry) -> np.ndarray:
    """Deepest point (N,) of the hand's surface inside the object mesh, metres (0 when apart)."""
    with torch.no_grad():
        points = hand_model.surface_cloud(torch.as_tensor(config, dtype=hand_model.dtype)).points.numpy()
    # Exact (ray-cast) distances only where the fast point-to-plane estimate says "near or inside".
    depth = np.zeros(points.shape[:2])
    candidates = geometry.approximate_signed_distance(points) < NEAR_SURFACE_M
    if candidates.any():
        depth[candidates] = np.clip(-geometry.signed_distance(points[candidates]), 0.0, None)
    return depth.max(axis=1)


def _result_set(grasps, refined, outcomes, penetration, params) -> GraspSet:
    extras = {key: value for key, value in grasps.extras.items() if key == 'id'}
    n = len(grasps)
    extras.update(
        physics_checked=np.ones(n, dtype=bool),
        valid=np.array([o.valid for o in outcomes]),
        displacement_m=np.stack([o.displacement_m for o in outcomes]),
        penetration_m=penetration,
        failure_reason=np.array([o.failure_reason for o in outcomes], dtype=str),
        physics_protocol=np.array([params.protocol] * n, dtype=str),
        protocol_detail=np.array([params.protocol_tag] * n, dtype=str),
        settle_displacement_m=np.array([o.settle_displacement_m for o in outcomes]),
    )
    # The base rotation is not refined: keep the caller's matrix exactly.
    return GraspSet(grasps.hand, grasps.rotation, refined[:, :3], refined[:, 6:], grasps.object_name,
                    grasps.frame_id, extras)


_DEFAULT_VALIDATOR = None


def validate_grasp_set(grasps: GraspSet, object_name: str,
                       validator: PhysicsValidator | None = None) -> GraspSet:
    """Judge grasps on a MultiDex object by name (paper protocol, refinement on); the library entry point.

    A module-wide PhysicsValidator keeps its worker processes and decomposed objects between calls.
    """
    global _DEFAULT_VALIDATOR
    if validator is None:
        if _DEFAULT_VALIDATOR is None:
            _DEFAULT_VALIDATOR = PhysicsValidator()
        validator = _DEFAULT_VALIDATOR
    target = validator.prepare_object(mesh=load_object(object_name).mesh)
    judged, _ = validator.validate(grasps, target)
    judged.object_name = object_name
    return judged
