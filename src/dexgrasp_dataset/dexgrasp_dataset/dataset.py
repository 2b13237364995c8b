"""The DexGrasp grasp dataset: one shard per (hand, object, seed), an index, and the loader training reads.

Layout (``DATASET_VERSION`` 2) under a root folder::

    index.json                        {"format": "dexgrasp_grasp_dataset", "version": 2,
                                       "configs": {tag: config}, "shards": [...]}
    <hand>/<object>__seed<k>.npz      a dexgrasp_hands GraspSet file (format 2), one row per grasp, with
                                      the shard's metadata (what index.json lists) as its metadata record
    configs/<tag>.json                the synthesis config of the shards with that ``config_tag``
    <hand>/<object>__seed<k>-<mode>.npz  the same for a grasp mode other than 'flexion' (e.g. 'scissor')

A validated shard holds the grasps that passed the Physics Discriminator (``valid``); the candidates that
failed are counted in its metadata (``n_tried``) but not stored. An unvalidated shard (no physics engine)
holds every candidate, for development.

Per grasp (GraspSet arrays): ``rotation`` (3, 3) and ``translation`` (3,) of the hand base in the object
frame (metres), ``theta`` (dof,) in ``HandModel.joint_names`` order, and extras: ``energy`` and its terms
(``energy_fc``, ``energy_distance``, ...), ``contact_distance_m`` (largest contact-to-surface distance),
``penetration_m`` (geometric, ``synthesis.penetration_depth``), ``candidate_ok`` (passes the geometric
pre-filter), ``physics_validated``, and when validated ``valid``, ``displacement_m`` (6,) and
``physics_penetration_m``. Shard metadata: hand, object, split, seed, ``grasp_mode`` (absent: flexion),
``n_tried``, ``n_candidate_ok``, ``n_valid`` (null when not validated), ``validated``, ``seconds`` (CPU
seconds of the synthesis) and the tag of its synthesis config, which is written once per tag to
``configs/<tag>.json``. ``index.json`` is rebuilt from the shards and config files, so a crash between a
shard and the index loses nothing; it lists each config once under ``configs``
(``index['configs'][shard['config_tag']]``). Files are written to a temporary name and renamed (atomic).

Version 1 kept every candidate in a float64 GraspSet file (format 1) with the metadata in a ``.json``
beside it; ``migrate_dataset`` rewrites such a root as version 2 (in place, resumable).
"""
from collections import defaultdict
from dataclasses import dataclass, field
from functools import lru_cache
import json
import math
import os
from pathlib import Path
import tempfile

import numpy as np
import torch

from dexgrasp_hands.grasp_set import GraspSet, read_metadata
from dexgrasp_hands.hand_specs import hand_spec, POSE_DIM

DATASET_FORMAT = 'dexgrasp_grasp_dataset'
DATASET_VERSION = 2
INDEX_NAME = 'index.json'
CONFIGS_DIR = 'configs'       # <root>/configs/<tag>.json: each synthesis config once
DEFAULT_ROOT = Path('src/dexgrasp_dataset/data')   # the committed dataset, relative to the repository
# Valid grasps deeper in the object than this are left out of training: the physics test alone accepts
# grasps sunk 2 cm into an object (Barrett's thick links), and a model trained on them learns to penetrate.
# 1 cm keeps every valid grasp of the slim hands and is below the paper's 15.4 mm collision depth.
MAX_TRAINING_PENETRATION_M = 0.01


@dataclass(frozen=True)
class PoseTolerance:
    """Two grasps of one hand on one object are the same grasp when they differ by less than all of these."""

    translation_m: float = 0.01
    rotation_rad: float = math.radians(10.0)
    joint_rad: float = 0.1           # largest difference over the joints


# The loader keeps one grasp of each such group, so "N grasps" of a pair means N distinct grasps.
DISTINCT_TOLERANCE = PoseTolerance()


def shard_stem(hand: str, object_name: str, seed: int, grasp_mode: str = 'flexion') -> str:
    """Return ``<hand>/<object>__seed<k>``, with ``-<mode>`` for other grasp modes (relative to the root)."""
    suffix = '' if grasp_mode == 'flexion' else f'-{grasp_mode}'
    return f'{hand_spec(hand).name}/{object_name}__seed{seed}{suffix}'


def _atomic_write_bytes(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # the temporary keeps the suffix: numpy would append '.npz' to any other name
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix='.tmp-', suffix=path.suffix)
    os.close(handle)
    try:
        write(Path(temporary))
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def write_shard(root, grasps: GraspSet, metadata: dict) -> Path:
    """Write one shard with its metadata, atomically; return its path.

    A validated shard keeps only its valid grasps (the dataset holds what passed the physics tests).
    """
    root = Path(root)
    stem = shard_stem(grasps.hand, grasps.object_name, int(metadata['seed']),
                      metadata.get('grasp_mode', 'flexion'))
    if metadata.get('validated'):
        grasps = grasps.subset(np.asarray(grasps.extras['valid'], dtype=bool))
    metadata = dict(metadata, file=f'{stem}.npz', dataset_version=DATASET_VERSION)
    if 'config' in metadata and metadata.get('config_tag'):
        _write_config(root, metadata['config_tag'], metadata.pop('config'))
    path = root / f'{stem}.npz'
    _atomic_write_bytes(path, lambda temporary: grasps.save(temporary, metadata))
    return path


def _write_config(root: Path, tag: str, config: dict) -> None:
    """Write a synthesis config once per tag (``configs/<tag>.json``), not into every shard's metadata."""
    path = root / CONFIGS_DIR / f'{tag}.json'
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write_bytes(path, lambda p: p.write_text(json.dumps(config, indent=1, sort_keys=True)))


def shard_done(root, hand: str, object_name: str, seed: int, grasp_mode: str = 'flexion') -> bool:
    """Return True when the shard is on disk (it is written whole or not at all)."""
    return (Path(root) / f'{shard_stem(hand, object_name, seed, grasp_mode)}.npz').exists()


def unused_seeds(root, hand: str, object_name: str, count: int, grasp_mode: str = 'flexion') -> list:
    """Return the ``count`` smallest seeds (from 0) that have no shard of this pair and mode on disk.

    ``synthesize_grasps --new-seeds`` extends every pair by its own next seeds, so pairs whose seeds ran
    ahead (Barrett, cheap at 500 steps) and pairs that lag need no seed bookkeeping by hand.
    """
    seeds, seed = [], 0
    while len(seeds) < count:
        if not shard_done(root, hand, object_name, seed, grasp_mode):
            seeds.append(seed)
        seed += 1
    return seeds


def shard_paths(root) -> list:
    """Return the shard files under ``root``, sorted ('[!.]': not a temporary being written)."""
    return sorted(Path(root).glob('*/[!.]*__seed*.npz'))


def legacy_shards(root) -> list:
    """Return the metadata files of version 1 shards under ``root`` (``migrate_dataset`` rewrites them)."""
    return sorted(Path(root).glob('*/[!.]*__seed*.json'))


def check_current(root) -> None:
    """Raise ValueError naming ``migrate_dataset`` when ``root`` holds version 1 shards."""
    legacy = legacy_shards(root)
    if legacy:
        raise ValueError(f'{root}: {len(legacy)} shards of dataset version 1 (e.g. {legacy[0]}); '
                         f'run migrate_dataset --root {root} first')


def rebuild_index(root) -> dict:
    """Collect every shard's metadata into ``index.json`` (atomic); return the index.

    The configs go to ``configs`` once per tag and the entries one per line: repeating a config in each of
    thousands of entries made the index as large as all the shards' metadata together.
    """
    root = Path(root)
    check_current(root)
    configs = {path.stem: json.loads(path.read_text())
               for path in sorted((root / CONFIGS_DIR).glob('[!.]*.json'))}
    shards = [read_metadata(path) for path in shard_paths(root)]
    index = {'format': DATASET_FORMAT, 'version': DATASET_VERSION, 'configs': configs, 'shards': shards}
    _atomic_write_bytes(root / INDEX_NAME, lambda p: p.write_text(_index_text(index)))
    return index


def migrate_shard(root, metadata_path: Path) -> dict:
    """Rewrite one version 1 shard (GraspSet file + metadata ``.json``) as version 2; return its metadata.

    The ``.npz`` is replaced first and the ``.json`` removed last, so an interrupted migration repeats the
    shard (format 1 and 2 files both load) and loses nothing.
    """
    metadata = json.loads(Path(metadata_path).read_text())
    grasps = GraspSet.load(Path(root) / metadata['file'])
    metadata.pop('file', None)
    write_shard(root, grasps, metadata)
    Path(metadata_path).unlink()
    return metadata


def _index_text(index: dict) -> str:
    """Return the index as JSON with one shard per line (small, and diffs show the shards that changed)."""
    lines = [f' {json.dumps(key)}: {json.dumps(value, sort_keys=True)},' for key, value in index.items()
             if key != 'shards']
    shards = ',\n'.join(f'  {json.dumps(shard, sort_keys=True)}' for shard in index['shards'])
    return '{\n' + '\n'.join(lines) + '\n "shards": [\n' + shards + '\n ]\n}\n'


def read_index(root) -> dict:
    """Read and check ``index.json``."""
    path = Path(root) / INDEX_NAME
    index = json.loads(path.read_text())
    if index.get('format') != DATASET_FORMAT or index.get('version') != DATASET_VERSION:
        hint = ' (run migrate_dataset)' if index.get('version') == 1 else ''
        raise ValueError(f'{path}: format {index.get("format")!r} version {index.get("version")!r}; '
                         f'this code reads {DATASET_FORMAT!r} version {DATASET_VERSION}{hint}')
    return index


@lru_cache(maxsize=8)
def _hand_model(hand: str):
    from dexgrasp_hands.hand_model import HandModel
    return HandModel(hand, n_surface_points=64)


@dataclass
class GraspDataset:
    """Grasps of several hands and objects, as the training code reads them.

    ``h`` (N, 27) is the paper's pose vector in the object frame rotated by R^-1 (``HandModel.canonical_h``),
    ``mask`` (N, 27) marks its real entries, ``hand_class`` (N,) the class id, ``rotation`` (N, 3, 3)
    and
    ``translation`` (N, 3) the pose in the object frame; ``object_names`` (N,) and ``extras`` per grasp.
    """

    hand_class: np.ndarray
    object_names: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    h: np.ndarray
    mask: np.ndarray
    extras: dict

    def __len__(self) -> int:
        """Return the number of grasps."""
        return len(self.h)


def same_grasp(grasps: GraspSet, others: GraspSet,
               tolerance: PoseTolerance = DISTINCT_TOLERANCE) -> np.ndarray:
    """Return (N, M) True where grasp i of ``grasps`` and grasp j of ``others`` are the same grasp."""
    near = np.linalg.norm(grasps.translation[:, None] - others.translation[None], axis=-1)
    near = near < tolerance.translation_m
    cosine = (np.einsum('aij,bij->ab', grasps.rotation, others.rotation) - 1.0) / 2.0
    near &= np.arccos(np.clip(cosine, -1.0, 1.0)) < tolerance.rotation_rad
    near &= np.abs(grasps.theta[:, None] - others.theta[None]).max(axis=-1, initial=0.0) < tolerance.joint_rad
    return near


def distinct_mask(grasps: GraspSet, earlier: list = (),
                  tolerance: PoseTolerance = DISTINCT_TOLERANCE) -> np.ndarray:
    """Return (N,) True for each grasp unlike all of ``earlier`` (sets) and all grasps before it."""
    keep = np.ones(len(grasps), dtype=bool)
    for other in earlier:
        if len(other) and len(grasps):
            keep &= ~same_grasp(grasps, other, tolerance).any(axis=1)
    duplicates = same_grasp(grasps, grasps, tolerance)
    for i in range(len(grasps)):
        if keep[i]:
            keep[i + 1:] &= ~duplicates[i, i + 1:]
    return keep


def load_grasp_sets(root, hands=None, objects=None, split=None, include_unvalidated: bool = False,
                    max_penetration_m: float | None = MAX_TRAINING_PENETRATION_M,
                    distinct: bool = True) -> list:
    """Return the GraspSets of the matching shards, each cut to its valid grasps.

    Validated shards keep only ``valid`` grasps no deeper than ``max_penetration_m`` (physics
    penetration; None: no cap). Unvalidated shards are left out unless ``include_unvalidated``, then they
    keep their ``candidate_ok`` grasps (for development only). With ``distinct`` a grasp that repeats an
    earlier one of the same hand and object (``DISTINCT_TOLERANCE``, shards in index order) is left out.
    """
    return [grasps for _, grasps in kept_shards(root, hands, objects, split, include_unvalidated,
                                                max_penetration_m, distinct)]


def kept_shards(root, hands=None, objects=None, split=None, include_unvalidated: bool = False,
                max_penetration_m: float | None = MAX_TRAINING_PENETRATION_M, distinct: bool = True):
    """Yield (index entry, GraspSet cut to what training keeps) per matching shard, as ``load_grasp_sets``."""
    index = read_index(root)
    hands = None if hands is None else {hand_spec(hand).name for hand in hands}
    kept_of_pair = {}
    for shard in index['shards']:
        if hands is not None and shard['hand'] not in hands:
            continue
        if objects is not None and shard['object'] not in objects:
            continue
        if split is not None and shard['split'] != split:
            continue
        if not shard['validated'] and not include_unvalidated:
            continue
        grasps = GraspSet.load(Path(root) / shard['file'])
        grasps = grasps.subset(_kept(grasps, shard['validated'], max_penetration_m))
        earlier = kept_of_pair.setdefault((shard['hand'], shard['object']), [])
        if distinct:
            grasps = grasps.subset(distinct_mask(grasps, earlier))
        earlier.append(grasps)
        yield shard, grasps


STARVED_AFTER_TRIED = 64   # candidates of a pair in one grasp mode and config before its yield is judged


@dataclass
class PairCount:
    """What the dataset holds for one (hand, object) pair.

    ``kept``: the grasps training keeps; ``configs``: per (grasp mode, synthesis config tag) the grasps
    kept and the candidates tried (validated shards only); ``modes`` sums them per grasp mode. A yield
    counts kept grasps, not valid ones: a grasp that holds but sinks 2 cm into the object does not fill
    the pair.
    """

    kept: int = 0
    configs: dict = field(default_factory=dict)   # {(grasp mode, config tag): [kept, tried]}

    @property
    def modes(self) -> dict:
        """Return {grasp mode: [kept, tried]} over all configs."""
        totals = {}
        for (mode, _), (kept, tried) in self.configs.items():
            total = totals.setdefault(mode, [0, 0])
            total[0] += kept
            total[1] += tried
        return totals

    def yield_of(self, grasp_mode: str, config_tag: str | None = None) -> tuple:
        """Return (kept, tried) of ``grasp_mode``, of one config with ``config_tag`` ((0, 0): none tried)."""
        if config_tag is None:
            return tuple(self.modes.get(grasp_mode, (0, 0)))
        return tuple(self.configs.get((grasp_mode, config_tag), (0, 0)))

    def starved(self, grasp_mode: str, min_yield: float, config_tag: str | None = None) -> bool:
        """Return True when ``grasp_mode`` was tried often enough and kept less than ``min_yield`` of it.

        With ``config_tag`` only that synthesis config's candidates count (so a new config, e.g. more
        annealing steps, gets its own trial on a pair given up under another); without, all of the mode's.
        """
        kept, tried = self.yield_of(grasp_mode, config_tag)
        return tried >= STARVED_AFTER_TRIED and kept < min_yield * tried


def pair_counts(root) -> dict:
    """Return {(hand, object): PairCount} over the validated shards under ``root`` (empty: no index).

    Kept grasps are counted as training loads them (``load_grasp_sets``: valid, under the penetration cap,
    distinct).
    """
    if not (Path(root) / INDEX_NAME).exists():
        return {}
    counts = defaultdict(PairCount)
    for shard, grasps in kept_shards(root):
        count = counts[shard['hand'], shard['object']]
        config_key = (shard.get('grasp_mode', 'flexion'), shard.get('config_tag'))
        totals = count.configs.setdefault(config_key, [0, 0])
        totals[0] += len(grasps)
        totals[1] += int(shard['n_tried'])
        count.kept += len(grasps)
    return dict(counts)


def _kept(grasps: GraspSet, validated: bool, max_penetration_m: float | None) -> np.ndarray:
    if not validated:
        return np.asarray(grasps.extras['candidate_ok'], dtype=bool)
    keep = np.asarray(grasps.extras['valid'], dtype=bool)
    if max_penetration_m is not None and 'physics_penetration_m' in grasps.extras:
        keep &= np.asarray(grasps.extras['physics_penetration_m']) <= max_penetration_m
    return keep


def shard_kept_alone(root, metadata: dict,
                     max_penetration_m: float | None = MAX_TRAINING_PENETRATION_M) -> int:
    """Return how many grasps of one written shard training keeps, counting no repeats of other shards.

    An upper bound of what the shard adds to its pair: ``kept_shards`` also leaves out the grasps that
    repeat an earlier shard's (rare: 26 of 16,945 on the training objects of the committed dataset).
    """
    stem = shard_stem(metadata['hand'], metadata['object'], int(metadata['seed']),
                      metadata.get('grasp_mode', 'flexion'))
    grasps = GraspSet.load(Path(root) / f'{stem}.npz')
    grasps = grasps.subset(_kept(grasps, bool(metadata['validated']), max_penetration_m))
    return int(distinct_mask(grasps).sum())


def load_dataset(root, hands=None, objects=None, split=None, include_unvalidated: bool = False,
                 max_penetration_m: float | None = MAX_TRAINING_PENETRATION_M,
                 distinct: bool = True) -> GraspDataset:
    """Load the matching grasps with their canonical pose vectors h (see ``GraspDataset``)."""
    parts = {key: [] for key in ('hand_class', 'object_names', 'rotation', 'translation', 'h', 'mask')}
    extras = {}
    for grasps in load_grasp_sets(root, hands, objects, split, include_unvalidated, max_penetration_m,
                                  distinct):
        if len(grasps) == 0:
            continue
        model = _hand_model(grasps.hand)
        as_tensor = dict(dtype=torch.float64)
        h = model.canonical_h(torch.as_tensor(grasps.rotation, **as_tensor),
                              torch.as_tensor(grasps.translation, **as_tensor),
                              torch.as_tensor(grasps.theta, **as_tensor)).numpy()
        parts['hand_class'].append(np.full(len(grasps), model.class_id))
        parts['object_names'].append(np.full(len(grasps), grasps.object_name))
        parts['rotation'].append(grasps.rotation)
        parts['translation'].append(grasps.translation)
        parts['h'].append(h)
        parts['mask'].append(np.broadcast_to(model.mask.numpy(), h.shape))
        for key in ('energy', 'penetration_m', 'contact_distance_m'):
            extras.setdefault(key, []).append(np.asarray(grasps.extras[key]))
    if not parts['h']:
        empty = np.zeros((0, POSE_DIM))
        return GraspDataset(np.zeros(0, int), np.zeros(0, str), np.zeros((0, 3, 3)), np.zeros((0, 3)),
                            empty, empty, {})
    joined = {key: np.concatenate(value) for key, value in parts.items()}
    return GraspDataset(**joined, extras={key: np.concatenate(value) for key, value in extras.items()})
