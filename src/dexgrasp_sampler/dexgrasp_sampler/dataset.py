"""Training data: the grasp dataset's canonical poses with each grasp's object cloud rotated by R^T.

Reads ``dexgrasp_dataset.dataset.load_dataset`` (validated ``valid`` grasps by default). Development runs
may add unvalidated shards (``include_unvalidated``) or even the grasps that failed the geometric
pre-filter (``raw_unfiltered``); both flags end up in the checkpoint's ``data`` record.

A hold-mask model (``ModelConfig.use_hold_mask``) also sees, per grasp, a hold region on its object cloud:
the points within a random radius of the posed hand are ``HOLD``, the others ``KEEP_AWAY`` (``hold_masks``),
so at sampling time a region asks for a grasp near its points and away from the others.
"""
from dataclasses import dataclass, replace
import hashlib
from pathlib import Path

import numpy as np
import torch

from dexgrasp_dataset.dataset import DATASET_VERSION, INDEX_NAME, GraspDataset, load_dataset, read_index
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.hand_specs import hand_spec, HAND_NAMES
from dexgrasp_hands.objects import evaluation_only, load_object, multidex_split, named_objects, \
    sample_object_cloud

from .config import ANY, HOLD, KEEP_AWAY, TrainConfig
from .hand_cloud import hand_model
from .model.pointnet import fps_order


@dataclass
class TrainingData:
    """Arrays (N, ...) of canonical grasps and the FPS-ordered cloud (P, 3) of every object."""

    h: np.ndarray                  # (N, 27) canonical (R^T t, theta, 0...)
    mask: np.ndarray               # (N, 27)
    hand_class: np.ndarray         # (N,)
    rotation: np.ndarray           # (N, 3, 3) base rotation R in the object frame
    object_index: np.ndarray       # (N,) into object_names / object_clouds
    object_names: list
    object_clouds: np.ndarray      # (n_objects, P, 3), centred object frame, FPS order
    info: dict                     # what data this is (goes into the checkpoint)
    hand_distance: np.ndarray | None = None   # (N, P) float16: each cloud point's distance to the posed hand

    def __len__(self) -> int:
        """Return the number of grasps."""
        return len(self.h)

    def batch(self, index: np.ndarray, device='cpu', object_neighbours: list | None = None) -> dict:
        """Return a training batch: canonical h, mask, class and the object cloud rotated by R^T.

        ``object_neighbours``: the object encoder's k-NN indices of every object cloud (one tensor
        (n_objects, S, k) per level, ``PointCloudEncoder.neighbours(object_clouds)``); rotating a cloud
        keeps them, so each grasp's are looked up instead of searched again.
        """
        rotation = torch.as_tensor(self.rotation[index], dtype=torch.float32)
        objects = torch.as_tensor(self.object_index[index])
        clouds = torch.as_tensor(self.object_clouds, dtype=torch.float32)[objects]
        batch = {
            'h': torch.as_tensor(self.h[index], dtype=torch.float32).to(device),
            'mask': torch.as_tensor(self.mask[index], dtype=torch.float32).to(device),
            'hand_class': torch.as_tensor(self.hand_class[index], dtype=torch.long).to(device),
            'object_points': torch.einsum('bji,bnj->bni', rotation, clouds).to(device),
        }
        if object_neighbours is not None:
            batch['object_neighbours'] = [level[objects.to(level.device)] for level in object_neighbours]
        return batch

    def hold_masks(self, index: np.ndarray, rng: np.random.Generator, share: float, radius_m: tuple):
        """Return (B, P) float32 hold regions of grasps ``index`` (``HOLD``, ``KEEP_AWAY``, ``ANY``).

        A ``share`` of them mark the points within a radius (uniform in ``radius_m``) of the posed hand
        ``HOLD`` and the others ``KEEP_AWAY``; the rest are ``ANY`` everywhere (no region: any grasp).
        """
        if self.hand_distance is None:
            raise ValueError('hold masks need hand_distance (with_hand_distances)')
        radius = rng.uniform(*radius_m, size=(len(index), 1))
        near = self.hand_distance[index].astype(np.float32) < radius
        regions = np.where(near, HOLD, KEEP_AWAY).astype(np.float32)
        return np.where(rng.random((len(index), 1)) < share, regions, ANY).astype(np.float32)

    def with_hand_distances(self, n_hand_points: int = 1024, chunk: int = 256) -> 'TrainingData':
        """Return this data with ``hand_distance`` filled: every cloud point to the grasp's posed hand."""
        distances = np.empty((len(self), self.object_clouds.shape[1]), np.float16)
        for class_id in np.unique(self.hand_class):
            model = HandModel(HAND_NAMES[int(class_id)], n_surface_points=n_hand_points, seed=0)
            rows = np.flatnonzero(self.hand_class == class_id)
            for start in range(0, len(rows), chunk):
                part = rows[start:start + chunk]
                distances[part] = self._hand_distance(model, part)
        return replace(self, hand_distance=distances)

    def with_single_views(self, copies: int, n_object_points: int) -> 'TrainingData':
        """Return this data plus ``copies`` depth-camera views of each object, each with all its grasps.

        A view is centred as the sampler centres any cloud (``prepare_cloud``: its own bounding box), so
        each copied grasp is moved by the view's centre: the network learns where the unseen side is.
        """
        from .sampler import prepare_cloud
        names, clouds, rows, h, view_index = [], [], [], [], []
        for index, name in enumerate(self.object_names):
            mesh = load_object(name).mesh
            own = np.flatnonzero(self.object_index == index)
            for k in range(copies):
                points = single_view_points(mesh, *training_view(name, k, copies), seed=k)
                cloud, centre = prepare_cloud(points, n_object_points)
                names.append(f'{name}{VIEW_SUFFIX}{k}')
                clouds.append(cloud)
                rows.append(own)
                view_index.append(np.full(len(own), len(self.object_names) + len(names) - 1))
                moved = self.h[own].copy()
                moved[:, :3] -= np.einsum('nji,j->ni', self.rotation[own], centre)   # R^T (t - c)
                h.append(moved)
        if not names:
            return self
        rows = np.concatenate(rows)
        info = dict(self.info, single_view_copies=copies, n_grasps_with_views=int(len(self.h) + len(rows)))
        return TrainingData(np.concatenate([self.h, *h]).astype(np.float32),
                            np.concatenate([self.mask, self.mask[rows]]),
                            np.concatenate([self.hand_class, self.hand_class[rows]]),
                            np.concatenate([self.rotation, self.rotation[rows]]),
                            np.concatenate([self.object_index, *view_index]), self.object_names + names,
                            np.concatenate([self.object_clouds, np.stack(clouds)]).astype(np.float32), info)

    @torch.no_grad()
    def _hand_distance(self, model, rows) -> np.ndarray:
        h = torch.as_tensor(self.h[rows], dtype=torch.float32)
        hand = model.surface_cloud(model.config_from_canonical_h(h)).points          # canonical frame
        rotation = torch.as_tensor(self.rotation[rows], dtype=torch.float32)
        clouds = torch.as_tensor(self.object_clouds[self.object_index[rows]], dtype=torch.float32)
        clouds = torch.einsum('bji,bnj->bni', rotation, clouds)                    # R^T p, as in batch()
        return torch.cdist(clouds, hand).amin(dim=2).numpy()


# The single view's sensor: the benchmarks' camera (dexgrasp_hands.camera) at 320 x 240 (a D4xx-class
# sensor at half resolution), so that a view holds about as many points as the 2048 of a full cloud
# (0.5k-4k on the test and wide held-out objects) and a figure measures the missing side, not sparsity.
SINGLE_VIEW_PIXELS = (320, 240)
VIEW_SUFFIX = '#view'     # a training object name plus this and k: the k-th camera view of that object
TRAINING_VIEW_ELEVATIONS_DEG = (20.0, 45.0)   # alternating, so training sees low and high cameras


def single_view_points(mesh, azimuth_deg: float, elevation_deg: float | None = None,
                       seed: int = 0) -> np.ndarray:
    """Return one noisy depth view of ``mesh`` (points in its frame) by the single-view sensor, 0.5 m away."""
    from dexgrasp_hands.camera import benchmark_view, BENCHMARK_FOV_DEG, PinholeIntrinsics
    sensor = PinholeIntrinsics.from_fov(*SINGLE_VIEW_PIXELS, BENCHMARK_FOV_DEG)
    return benchmark_view(mesh, azimuth_deg, seed, sensor, elevation_deg).points('object')


def single_view_azimuth_deg(object_name: str) -> float:
    """Return the azimuth an object is first seen from (fixed by its name): ``--clouds single-view``'s."""
    import zlib
    return float(zlib.crc32(object_name.encode()) % 360)


def training_view(name: str, k: int, copies: int) -> tuple:
    """Return (azimuth, elevation), degrees, of an object's k-th training view.

    The views are spread round the object from ``single_view_azimuth_deg``; elevations alternate.
    """
    elevation = TRAINING_VIEW_ELEVATIONS_DEG[k % len(TRAINING_VIEW_ELEVATIONS_DEG)]
    return (single_view_azimuth_deg(name) + 360.0 * k / copies) % 360, elevation


def object_cloud(name: str, n_points: int, seed: int = 0) -> np.ndarray:
    """Return the centred cloud (n_points, 3) of a named object, in FPS order (2x oversampled, then FPS)."""
    cloud = sample_object_cloud(load_object(name).mesh, 2 * n_points, seed).points
    return cloud[fps_order(cloud, n_points)].astype(np.float32)


def _raw_grasp_sets(root: Path, hands, objects) -> list:
    """Every stored grasp, pre-filter passed or not (development only).

    That is every candidate of an unvalidated shard, but only the valid ones of a validated shard: the
    dataset does not store the candidates that failed the physics tests.
    """
    sets = []
    for shard in read_index(root)['shards']:
        if (hands and shard['hand'] not in hands) or (objects and shard['object'] not in objects):
            continue
        sets.append(GraspSet.load(root / shard['file']))
    return sets


def _joined(datasets: list) -> GraspDataset:
    """One GraspDataset of several roots' (their grasps one after another)."""
    if len(datasets) == 1:
        return datasets[0]
    arrays = {name: np.concatenate([getattr(d, name) for d in datasets])
              for name in ('hand_class', 'object_names', 'rotation', 'translation', 'h', 'mask')}
    filled = [d for d in datasets if len(d.h)]
    keys = set.intersection(*(set(d.extras) for d in filled)) if filled else set()
    extras = {key: np.concatenate([d.extras[key] for d in filled]) for key in keys}
    return GraspDataset(**arrays, extras=extras)


def build_training_data(grasp_sets_or_dataset, n_object_points: int, cloud_seed: int = 0,
                        info: dict | None = None) -> TrainingData:
    """Assemble TrainingData from a ``GraspDataset`` or a list of GraspSets."""
    if isinstance(grasp_sets_or_dataset, list):
        parts = {key: [] for key in ('h', 'mask', 'hand_class', 'rotation', 'names')}
        for grasps in grasp_sets_or_dataset:
            if len(grasps) == 0:
                continue
            model = hand_model(grasps.hand)
            as64 = dict(dtype=torch.float64)
            h = model.canonical_h(torch.as_tensor(grasps.rotation, **as64),
                                  torch.as_tensor(grasps.translation, **as64),
                                  torch.as_tensor(grasps.theta, **as64)).numpy()
            parts['h'].append(h)
            parts['mask'].append(np.broadcast_to(model.mask.numpy(), h.shape))
            parts['hand_class'].append(np.full(len(h), model.class_id))
            parts['rotation'].append(grasps.rotation)
            parts['names'].append(np.full(len(h), grasps.object_name))
        if not parts['h']:
            raise ValueError('no grasps to train on')
        h, mask, hand_class, rotation, names = (np.concatenate(parts[k]) for k in
                                                ('h', 'mask', 'hand_class', 'rotation', 'names'))
    else:
        ds = grasp_sets_or_dataset
        h, mask, hand_class, rotation, names = ds.h, ds.mask, ds.hand_class, ds.rotation, ds.object_names
    if len(h) == 0:
        raise ValueError('no grasps to train on')
    object_names = sorted(set(names.tolist()))
    clouds = np.stack([object_cloud(name, n_object_points, cloud_seed) for name in object_names])
    lookup = {name: i for i, name in enumerate(object_names)}
    info = dict(info or {})
    info['n_grasps'] = int(len(h))
    info['grasps_per_hand'] = {HAND_NAMES[c]: int((hand_class == c).sum()) for c in np.unique(hand_class)}
    info['objects'] = object_names
    return TrainingData(np.asarray(h, np.float32), np.asarray(mask, np.float32), np.asarray(hand_class),
                        np.asarray(rotation, np.float32), np.array([lookup[n] for n in names.tolist()]),
                        object_names, clouds, info)


def load_training_data(config: TrainConfig, n_object_points: int) -> TrainingData:
    """Load the dataset the way ``config`` says, with a record of what was loaded."""
    root = Path(config.data_root)
    hands = {hand_spec(h).name for h in config.hands} or None
    objects = set(named_objects(list(config.objects))) or set(multidex_split()['train'])
    reserved = evaluation_only(sorted(objects))
    if reserved:    # the test split and the wide held-out set keep their meaning only if no model saw them
        raise ValueError(f'training objects {reserved} are kept for evaluation (MultiDex test or '
                         'dexgrasp_hands.objects.WIDE_HELD_OUT); leave them out')
    index_bytes = (root / INDEX_NAME).read_bytes()
    info = {'data_root': str(root.resolve()), 'dataset_version': DATASET_VERSION,
            'index_sha256': hashlib.sha256(index_bytes).hexdigest(),
            'include_unvalidated': config.include_unvalidated, 'raw_unfiltered': config.raw_unfiltered,
            'validated': not (config.include_unvalidated or config.raw_unfiltered)}
    if config.extra_data_roots:
        info['extra_data_roots'] = [{'data_root': str(Path(r).resolve()), 'index_sha256': hashlib.sha256(
            (Path(r) / INDEX_NAME).read_bytes()).hexdigest()} for r in config.extra_data_roots]
    if config.raw_unfiltered:
        if config.extra_data_roots:
            raise ValueError('raw_unfiltered reads one data root; leave extra_data_roots empty')
        source = _raw_grasp_sets(root, hands, objects)
        info['selection'] = 'every synthesized grasp (unvalidated, geometric pre-filter ignored)'
    else:
        source = _joined([load_dataset(r, hands=hands, objects=objects,
                                       include_unvalidated=config.include_unvalidated)
                          for r in [root, *map(Path, config.extra_data_roots)]])
        info['selection'] = ('valid grasps of validated shards' if not config.include_unvalidated
                             else 'valid grasps of validated shards + candidate_ok grasps of '
                             'unvalidated ones')
    data = build_training_data(source, n_object_points, config.object_cloud_seed, info)
    return data.with_single_views(config.single_view_copies, n_object_points)
