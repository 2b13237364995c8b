"""Collision models of an object seen only as a point cloud: full (fused) clouds and single depth views.

``cloud_collision_model(points, model, viewpoint)`` returns a ``CloudModel``: a closed surface (for the
refinement, the penetration depth and the Chamfer distance) and, where the model makes them itself, the
convex pieces MuJoCo collides with (otherwise CoACD cuts the surface, ``collision.convex_pieces``).

Models (``COLLISION_MODELS``; ``auto``, the default, is ``poisson`` for a full cloud and ``convex-hull`` for
a single view, as measured by ``crosscheck_reconstruction``):

* ``voxels`` -- the cloud's occupancy on a grid of ``voxel_m`` (from the object's size), closed by one voxel
  and filled inside; the pieces are the filled voxels merged into boxes along z and then y (no CoACD).
  Keeps openings wider than about two voxels (a mug's inside, a handle's hole); about 0.1 s per cloud.
* ``convex-hull`` -- one convex piece; loses every concavity.
* ``poisson`` -- ``reconstruction.reconstruct_mesh`` (screened Poisson, density-trimmed) cut by CoACD;
  seconds per cloud.

A single view (``viewpoint`` given: the camera's position in the cloud's frame; the origin of a camera-frame
cloud) shows only the side facing the camera, and a hand closing on the unseen side closes on nothing. Before
``voxels`` and ``convex-hull`` are built, each visible point is extruded away from the camera along its ray,
to a back plane as far behind the nearest point as the object is wide (the smaller of the cloud's two
extents across the view direction, at least the depth range it shows): the occluded volume, bounded by the
object's extent. ``poisson`` orients its normals towards the viewpoint instead.

Every model first drops statistical outliers (a camera's flying pixels) and needs what ``check_cloud``
needs.
"""
from dataclasses import dataclass
import hashlib
import time

import numpy as np
import open3d as o3d
from scipy import ndimage
from scipy.spatial import cKDTree, ConvexHull
import trimesh

from dexgrasp_hands.objects import view_depth

from .pieces import ConvexPieces
from .reconstruction import check_cloud, oriented_normals, reconstruct_mesh, ReconstructionError

COLLISION_MODELS = ('auto', 'voxels', 'voxel-hulls', 'voxels-raw', 'convex-hull', 'poisson')
# Chosen by crosscheck_reconstruction (README): on full clouds Poisson has the fewest false passes (5 %) and
# the best agreement with the true mesh (83 %); on single views the completed convex hull (28 % false
# passes, 68 % agreement; Poisson 47 %, 52 %). No model meets the goals yet.
DEFAULT_COLLISION_MODEL = 'auto'
AUTO_MODEL = {'full': 'poisson', 'single-view': 'convex-hull'}
VOXELS_PER_EXTENT = 28            # grid cells along the object's longest side
MIN_VOXEL_M, MAX_VOXEL_M = 0.003, 0.008
OUTLIER_NEIGHBOURS, OUTLIER_STD_RATIO = 16, 2.5
CHUNK_CELLS = 4                   # voxel-hulls: one convex piece per connected part of a 4 x 4 x 4 block


@dataclass
class CloudModel:
    """A collision model of a cloud: closed surface, convex pieces (None: CoACD cuts the surface)."""

    mesh: trimesh.Trimesh
    pieces: ConvexPieces | None
    method: str
    elapsed_s: float
    points_used: int


def check_model(model: str) -> str:
    """Return ``model`` or raise ValueError naming the known ones."""
    if model not in COLLISION_MODELS:
        raise ValueError(f'collision model {model!r}; expected one of {list(COLLISION_MODELS)}')
    return model


def drop_outliers(points: np.ndarray) -> np.ndarray:
    """Drop points far from their neighbours (mean distance > mean + 2.5 sigma over the cloud)."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    _, kept = cloud.remove_statistical_outlier(OUTLIER_NEIGHBOURS, OUTLIER_STD_RATIO)
    return points[np.asarray(kept, dtype=int)]


def voxel_size_m(points: np.ndarray) -> float:
    """Return the grid cell for a cloud: its longest extent / 28, within 3-8 mm."""
    extent = float((points.max(axis=0) - points.min(axis=0)).max())
    return float(np.clip(extent / VOXELS_PER_EXTENT, MIN_VOXEL_M, MAX_VOXEL_M))


def occluded_points(points: np.ndarray, viewpoint, step_m: float, depth_scale: float = 1.0,
                    mirror: bool = False) -> np.ndarray:
    """Return points filling the volume behind a single view, bounded by the object's extent (see module doc).

    Each point is moved away from ``viewpoint`` along its ray in steps of ``step_m`` until it reaches the
    back plane (``depth_scale`` times the object's width behind the nearest point); returns the original
    points and all the moved copies.
    """
    viewpoint = np.asarray(viewpoint, dtype=np.float64)
    try:
        frame = view_depth(points, viewpoint)
    except ValueError as error:
        raise ReconstructionError(str(error)) from error
    axis, depth, width = frame.axis, frame.depth, depth_scale * frame.width
    if mirror:        # the back mirrors the front about the object's middle (round objects: exact)
        back = np.maximum(depth, 2 * (depth.min() + width / 2) - depth)
    else:
        back = depth.min() + width
    rays = points - viewpoint
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    along = rays @ axis                                   # > 0 for points in front of the camera
    if (along <= 0.05).any():
        raise ReconstructionError(f'{int((along <= 0.05).sum())} points lie beside or behind the viewpoint; '
                                  'give the camera position the cloud was seen from')
    length = np.maximum(back - depth, 0.0) / along        # ray distance to the back
    steps = np.arange(step_m, float(length.max()) + step_m, step_m)
    moved = points[:, None, :] + rays[:, None, :] * steps[None, :, None]
    keep = steps[None, :] < length[:, None]
    ends = points + rays * np.clip(length, 0.0, None)[:, None]     # each ray's point on the back plane
    return np.concatenate([points, moved[keep], ends])


def _occupancy(points: np.ndarray, voxel_m: float, lattice: bool = False) -> tuple:
    """Return the closed, filled occupancy grid (bool, padded by 2 cells) and the grid origin."""
    origin = points.min(axis=0) - 2.5 * voxel_m
    index = np.floor((points - origin) / voxel_m).astype(int)
    shape = index.max(axis=0) + 3
    grid = np.zeros(shape, dtype=bool)
    grid[tuple(index.T)] = True
    # A camera's rays form a lattice: its extruded columns leave gaps where grid lines cross, which only a
    # 26-connected closing fills; on an even (fused) cloud that closing thickens thin walls by half.
    structure = np.ones((3, 3, 3), dtype=bool) if lattice else ndimage.generate_binary_structure(3, 1)
    closed = ndimage.binary_dilation(grid, structure)
    closed = ndimage.binary_fill_holes(closed)
    closed = ndimage.binary_erosion(closed, structure) | grid     # never lose a cell a point lies in
    return closed, origin


def _merge_runs(keys_per_step: list) -> list:
    """Merge equal keys in consecutive steps: [(key, first step, last step + 1)]."""
    merged, open_runs = [], {}
    for step, keys in enumerate(keys_per_step + [set()]):
        for key in list(open_runs):
            if key not in keys:
                merged.append((key, open_runs.pop(key), step))
        for key in keys:
            open_runs.setdefault(key, step)
    return merged


def _boxes(grid: np.ndarray) -> list:
    """Merge the filled cells into boxes: runs along z, equal runs in neighbouring y rows, then along x.

    Returns [(lo index (3,), hi index (3,))], exclusive upper bounds.
    """
    slabs = []                                  # per x: {(y0, y1, z0, z1)}
    for x in range(grid.shape[0]):
        rows = []
        for y in range(grid.shape[1]):
            column = np.concatenate([[False], grid[x, y], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(column))
            rows.append(set(zip(edges[::2].tolist(), edges[1::2].tolist())))
        slabs.append({(y0, y1, z0, z1) for (z0, z1), y0, y1 in _merge_runs(rows)})
    return [(np.array([x0, y0, z0]), np.array([x1, y1, z1]))
            for (y0, y1, z0, z1), x0, x1 in _merge_runs(slabs)]


# Corner i * 4 + j * 2 + k is (x_i, y_j, z_k); triangles wound anticlockwise seen from outside.
_BOX_FACES = np.array([[0, 1, 2], [1, 3, 2], [4, 6, 5], [5, 6, 7], [0, 4, 1], [1, 4, 5],
                       [2, 3, 6], [3, 7, 6], [0, 2, 4], [2, 6, 4], [1, 5, 3], [3, 5, 7]], dtype=np.int32)


def _box_vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64)
    return lo + corners * (hi - lo)


def _surface(grid: np.ndarray, origin: np.ndarray, voxel_m: float) -> trimesh.Trimesh:
    """Return the closed staircase surface of the filled cells: faces between filled and empty."""
    vertices, faces = [], []
    for axis in range(3):
        for direction in (-1, 1):
            neighbour = np.roll(grid, -direction, axis=axis)
            exposed = np.argwhere(grid & ~neighbour)
            if not len(exposed):
                continue
            square = _face_square(axis, direction)               # (4, 3) corner offsets, counter-clockwise
            corners = exposed[:, None, :] + square[None]
            base = sum(len(v) for v in vertices)
            vertices.append(corners.reshape(-1, 3))
            quads = base + np.arange(len(exposed))[:, None] * 4
            faces.append(np.concatenate([quads + [0, 1, 2], quads + [0, 2, 3]]))
    return trimesh.Trimesh(np.concatenate(vertices) * voxel_m + origin, np.concatenate(faces), process=True)


def _face_square(axis: int, direction: int) -> np.ndarray:
    """Return the corners of a cell's face on side ``direction`` of ``axis``, anticlockwise seen outside."""
    u, v = (axis + 1) % 3, (axis + 2) % 3
    offset = np.zeros(3)
    offset[axis] = 1.0 if direction > 0 else 0.0
    square = []
    for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
        corner = offset.copy()
        corner[u], corner[v] = a, b
        square.append(corner)
    square = np.array(square)
    return square if direction > 0 else square[::-1]


def _pieces_hash(points: np.ndarray, method: str) -> str:
    digest = hashlib.sha256(np.ascontiguousarray(points, dtype=np.float64).tobytes())
    digest.update(method.encode())
    return digest.hexdigest()[:24]


def _trim_outside(grid: np.ndarray, origin: np.ndarray, voxel_m: float, surface: tuple) -> np.ndarray:
    """Empty the rim cells whose centre lies outside the measured surface (points, outward normals).

    A cell holding a surface point reaches up to a whole cell beyond the surface (half a cell on average):
    an inflated object holds grasps that close on air. A rim cell within one cell of a surface point, on
    its outer side, is emptied when the cell inward of it (against the normal) stays filled, so a wall one
    cell thick keeps its cell. The rim then lies half a cell either side of the surface, zero on average.
    """
    points, normals = surface
    structure = ndimage.generate_binary_structure(3, 1)
    rim = np.argwhere(grid & ~ndimage.binary_erosion(grid, structure))
    centres = origin + (rim + 0.5) * voxel_m
    distance, nearest = cKDTree(points).query(centres)
    outside = (distance < voxel_m) & (((centres - points[nearest]) * normals[nearest]).sum(axis=1) > 0)
    inward = np.floor((centres - normals[nearest] * voxel_m - origin) / voxel_m).astype(int)
    inward = np.clip(inward, 0, np.array(grid.shape) - 1)
    drop = outside & grid[tuple(inward.T)]
    trimmed = grid.copy()
    trimmed[tuple(rim[drop].T)] = False
    return trimmed


_HALF_CORNERS = np.array([[i, j, k] for i in (-0.25, 0.25) for j in (-0.25, 0.25) for k in (-0.25, 0.25)])


def _chunk_hulls(grid: np.ndarray, origin: np.ndarray, voxel_m: float, chunk: int = CHUNK_CELLS) -> list:
    """Return [(vertices, faces)]: the convex hull of each connected part of every chunk^3 block of cells.

    Each filled cell stands for the cube of half its size around its centre (so a wall one cell thick
    stays a solid slab); blocks overlap by one cell, so neighbouring hulls overlap instead of leaving a
    groove. The hulls smooth the voxel steps over a block (a sagitta of about 1 mm on a 4 cm radius).
    """
    pieces = []
    for corner in np.ndindex(*(int(np.ceil(n / chunk)) for n in grid.shape)):
        start = np.array(corner) * chunk
        block = grid[start[0]:start[0] + chunk + 1, start[1]:start[1] + chunk + 1,
                     start[2]:start[2] + chunk + 1]
        if not block.any():
            continue
        labels, count = ndimage.label(block, structure=np.ones((3, 3, 3), dtype=bool))
        for label in range(1, count + 1):
            cells = np.argwhere(labels == label) + start
            corners = ((cells[:, None, :] + 0.5 + _HALF_CORNERS[None]).reshape(-1, 3)) * voxel_m + origin
            pieces.append(_hull(corners))
    return pieces


def _hull(points: np.ndarray) -> tuple:
    """Return (vertices, outward-wound triangles) of the convex hull of points (qhull, no trimesh)."""
    hull = ConvexHull(points)
    used = np.unique(hull.simplices)
    remap = np.zeros(len(points), dtype=np.int32)
    remap[used] = np.arange(len(used))
    faces = remap[hull.simplices]
    vertices = points[used]
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    flip = (np.cross(b - a, c - a) * hull.equations[:, :3]).sum(axis=1) < 0
    faces[flip] = faces[flip][:, ::-1]
    return vertices, faces


def voxel_model(points: np.ndarray, voxel_m: float | None = None, lattice: bool = False,
                surface: tuple | None = None, hulls: bool = False) -> tuple:
    """Return (closed surface, ConvexPieces of merged boxes) of the filled occupancy of ``points``.

    ``lattice``: the points come from a camera's pixel rays (a single view), see ``_occupancy``.
    ``surface``: (points, outward normals) of the measured surface: the rim is trimmed to it
    (``_trim_outside``). ``hulls``: the pieces are block-wise convex hulls (``_chunk_hulls``), not boxes.
    """
    voxel_m = voxel_m or voxel_size_m(points)
    grid, origin = _occupancy(points, voxel_m, lattice)
    if surface is not None:
        grid = _trim_outside(grid, origin, voxel_m, surface)
    key = _pieces_hash(points, f'voxels{voxel_m},trimmed={surface is not None},hulls={hulls}')
    if hulls:
        parts = _chunk_hulls(grid, origin, voxel_m)
        pieces = ConvexPieces([v for v, _ in parts], [f for _, f in parts], key)
    else:
        vertices = [_box_vertices(origin + lo * voxel_m, origin + hi * voxel_m) for lo, hi in _boxes(grid)]
        pieces = ConvexPieces(vertices, [_BOX_FACES] * len(vertices), key)
    return _surface(grid, origin, voxel_m), pieces


def cloud_collision_model(points: np.ndarray, model: str = DEFAULT_COLLISION_MODEL,
                          viewpoint=None, depth_scale: float = 1.0, mirror: bool = False) -> CloudModel:
    """Build collision model ``model`` of a cloud (N, 3); ``viewpoint``: camera position of a single view.

    Raises ReconstructionError for an unusable cloud (too few points, NaN, flat) or viewpoint.
    """
    check_model(model)
    if model == 'auto':
        model = AUTO_MODEL['full' if viewpoint is None else 'single-view']
    started = time.perf_counter()
    points = check_cloud(points)
    points = check_cloud(drop_outliers(points))
    if model == 'poisson':
        mesh, method = reconstruct_mesh(points, viewpoint=viewpoint)
        return CloudModel(mesh, None, method, time.perf_counter() - started, len(points))
    view = 'full' if viewpoint is None else ('single-view' + (f'x{depth_scale:g}' if depth_scale != 1 else '')
                                             + ('-mirror' if mirror else ''))
    voxel_m = voxel_size_m(points)
    solid = (occluded_points(points, viewpoint, voxel_m / 2, depth_scale, mirror) if viewpoint is not None
             else points)
    if model == 'convex-hull':
        hull = trimesh.Trimesh(solid).convex_hull
        pieces = ConvexPieces([np.asarray(hull.vertices)], [np.asarray(hull.faces, dtype=np.int32)],
                              _pieces_hash(solid, 'hull'))
        return CloudModel(hull, pieces, f'convex-hull/{view}', time.perf_counter() - started, len(points))
    # For a single view, normals towards the camera are the seen surface's outward ones.
    surface = (points, oriented_normals(points, viewpoint)) if model != 'voxels-raw' else None
    mesh, pieces = voxel_model(solid, voxel_m, lattice=viewpoint is not None, surface=surface,
                               hulls=model == 'voxel-hulls')
    return CloudModel(mesh, pieces, f'{model}/{view}/{voxel_m * 1000:.1f}mm', time.perf_counter() - started,
                      len(points))
