"""The object's collision model: a convex decomposition (CoACD), cached on disk by the mesh's hash.

MuJoCo collides meshes as their convex hulls, so a mug modelled as one mesh would have no opening; CoACD
cuts it into convex pieces that keep the handle's hole and the cup's inside. A decomposition takes seconds,
so it is stored as ``<cache_dir>/coacd/<sha256 of vertices, faces and settings>.npz`` and reused.
"""
from dataclasses import dataclass
import hashlib
import os
from pathlib import Path

import numpy as np
# Open3D must be loaded before CoACD: the other order fails with std::bad_cast (two libstdc++ builds).
import open3d  # noqa: F401
import trimesh

from .pieces import ConvexPieces

DEFAULT_CACHE_ENV = 'DEXGRASP_CACHE'
MIN_PIECE_VOLUME_M3 = 1e-9   # CoACD can emit slivers; MuJoCo refuses meshes with no volume


class DecompositionError(ValueError):
    """A mesh that cannot be turned into convex pieces (empty, flat, or CoACD failed)."""


@dataclass(frozen=True)
class CoacdSettings:
    """CoACD settings; lighter than its defaults (5-7 s per ContactDB object instead of ~30 s)."""

    threshold: float = 0.05          # concavity tolerance: 0.05 keeps a mug's handle hole
    max_convex_hull: int = 16
    preprocess_resolution: int = 30
    resolution: int = 1000
    mcts_iterations: int = 60
    mcts_max_depth: int = 2
    mcts_nodes: int = 10
    max_ch_vertex: int = 64          # MuJoCo's convex collision cost grows with hull vertices
    seed: int = 0


def default_cache_dir() -> Path:
    """``$DEXGRASP_CACHE`` or ``~/.cache/dexgrasp``."""
    return Path(os.environ.get(DEFAULT_CACHE_ENV, Path.home() / '.cache' / 'dexgrasp'))


def mesh_hash(mesh: trimesh.Trimesh, settings: CoacdSettings = CoacdSettings()) -> str:
    """Hash of the mesh geometry and the decomposition settings (same mesh, same pieces)."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    digest.update(repr(settings).encode())
    return digest.hexdigest()[:24]


def check_decomposable(mesh: trimesh.Trimesh) -> None:
    """Raise DecompositionError when a mesh has no faces, no volume or non-finite vertices."""
    if mesh is None or len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise DecompositionError(f'mesh has {0 if mesh is None else len(mesh.faces)} faces; need a closed '
                                 'surface of at least 4 triangles')
    if not np.isfinite(mesh.vertices).all():
        raise DecompositionError('mesh has NaN or inf vertices')
    if np.asarray(mesh.faces).max() >= len(mesh.vertices) or np.asarray(mesh.faces).min() < 0:
        raise DecompositionError(f'mesh faces index vertex {int(np.asarray(mesh.faces).max())}; the mesh has '
                                 f'{len(mesh.vertices)} vertices')
    extents = np.sort(mesh.extents)
    if extents[0] < 1e-4:
        extents_mm = np.round(mesh.extents * 1000, 2)
        raise DecompositionError(f'mesh is flat or degenerate: extents {extents_mm} mm; '
                                 'need a solid object at least 0.1 mm thick')


def convex_pieces(mesh: trimesh.Trimesh, cache_dir=None, settings: CoacdSettings = CoacdSettings(),
                  use_cache: bool = True) -> ConvexPieces:
    """Return the convex decomposition of ``mesh``, from the disk cache when it was computed before."""
    check_decomposable(mesh)
    key = mesh_hash(mesh, settings)
    cache_file = Path(cache_dir or default_cache_dir()) / 'coacd' / f'{key}.npz'
    if use_cache and cache_file.exists():
        return _read_pieces(cache_file, key)
    pieces = _run_coacd(mesh, settings)
    pieces = [piece for piece in pieces if _volume(*piece) > MIN_PIECE_VOLUME_M3]
    if not pieces:
        raise DecompositionError(f'CoACD gave no piece with volume above {MIN_PIECE_VOLUME_M3} m^3 for a '
                                 'mesh '
                                 f'of extents {np.round(mesh.extents * 1000, 1)} mm')
    result = ConvexPieces([p[0] for p in pieces], [p[1] for p in pieces], key)
    if use_cache:
        _write_pieces(cache_file, result)
    return result


def _run_coacd(mesh: trimesh.Trimesh, settings: CoacdSettings) -> list:
    import coacd  # imported late, after open3d (see the import note above)
    coacd.set_log_level('error')
    try:
        parts = coacd.run_coacd(
            coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)),
            threshold=settings.threshold, max_convex_hull=settings.max_convex_hull,
            preprocess_resolution=settings.preprocess_resolution, resolution=settings.resolution,
            mcts_iterations=settings.mcts_iterations, mcts_max_depth=settings.mcts_max_depth,
            mcts_nodes=settings.mcts_nodes, max_ch_vertex=settings.max_ch_vertex, seed=settings.seed)
    except Exception as error:  # CoACD raises bare RuntimeErrors from C++
        raise DecompositionError(f'CoACD failed on a mesh of {len(mesh.faces)} faces: {error}') from error
    return [(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int32)) for v, f in parts]


def _volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    if len(vertices) < 4:
        return 0.0
    try:
        return float(trimesh.Trimesh(vertices, faces, process=False).convex_hull.volume)
    except Exception:  # qhull refuses flat point sets
        return 0.0


def _write_pieces(path: Path, pieces: ConvexPieces) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for i, (vertices, faces) in enumerate(zip(pieces.vertices, pieces.faces)):
        arrays[f'vertices_{i}'] = vertices
        arrays[f'faces_{i}'] = faces
    temporary = path.with_suffix(f'.{os.getpid()}.tmp.npz')
    np.savez_compressed(temporary, count=len(pieces), **arrays)
    os.replace(temporary, path)   # atomic: parallel workers never read a half-written file


def _read_pieces(path: Path, key: str) -> ConvexPieces:
    with np.load(path) as data:
        count = int(data['count'])
        return ConvexPieces([data[f'vertices_{i}'] for i in range(count)],
                            [data[f'faces_{i}'] for i in range(count)], key)
