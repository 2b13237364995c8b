"""Full-shape and single-view (depth camera) clouds, resampling, rotation and normalization."""
import numpy as np
import open3d as o3d
from scipy.spatial.transform import Rotation


# A cloud as the robot gives it has about twice the points the network sees (2048 vs 1024); normals are
# estimated on that denser cloud, where the walls of a cup are better resolved.
NORMAL_CLOUD_FACTOR = 2


def normalize_cloud(points: np.ndarray) -> tuple:
    """Centre on the centroid and scale into the unit sphere; return (points, centre, scale).

    The same rule runs at training and inference time (it is named in the checkpoint), so a cloud
    in metres from any camera lands in the range the network saw.
    """
    points = np.asarray(points, dtype=np.float32)
    center = points.mean(axis=0)
    scale = float(np.linalg.norm(points - center, axis=1).max())
    scale = scale if scale > 1e-9 else 1.0
    return ((points - center) / scale).astype(np.float32), center, scale


def resample(points: np.ndarray, labels: np.ndarray | None, count: int, rng: np.random.Generator):
    """Pick ``count`` points (with replacement only when there are fewer)."""
    index = rng.choice(len(points), count, replace=len(points) < count)
    return points[index], (labels[index] if labels is not None else None)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Return a uniformly random 3x3 rotation matrix."""
    return Rotation.random(random_state=rng).as_matrix().astype(np.float32)


def camera_position(points: np.ndarray, view_direction: np.ndarray,
                    distance_factor: float = 3.0) -> np.ndarray:
    """Return where a camera looking from ``view_direction`` at ``distance_factor`` object radii stands."""
    center = points.mean(axis=0)
    size = float(np.linalg.norm(points - center, axis=1).max())
    return center + view_direction / np.linalg.norm(view_direction) * size * distance_factor


def visible_points(points: np.ndarray, view_direction: np.ndarray,
                   distance_factor: float = 3.0) -> np.ndarray:
    """Return the indices of the points a depth camera looking from ``view_direction`` sees (Open3D HPR)."""
    camera = camera_position(points, view_direction, distance_factor)
    size = float(np.linalg.norm(points - points.mean(axis=0), axis=1).max())
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    _, index = cloud.hidden_point_removal(camera, size * distance_factor * 100.0)
    return np.asarray(index, dtype=np.int64)


def partial_view(points: np.ndarray, labels: np.ndarray, rng: np.random.Generator,
                 noise_fraction: float = 0.005) -> tuple:
    """Simulate one depth-camera view: keep the visible side, add range noise."""
    seen, seen_labels, _ = partial_view_from(points, labels, rng, noise_fraction)
    return seen, seen_labels


def partial_view_from(points: np.ndarray, labels: np.ndarray, rng: np.random.Generator,
                      noise_fraction: float = 0.005) -> tuple:
    """``partial_view`` that also returns the camera position (points, labels, camera (3,))."""
    direction = rng.normal(size=3)
    index = visible_points(points, direction)
    if len(index) < 32:  # a degenerate view (flat object seen edge-on): fall back to the full shape
        index = np.arange(len(points))
    seen = points[index]
    size = float(np.ptp(points, axis=0).max())
    seen = seen + rng.normal(scale=noise_fraction * size, size=seen.shape).astype(np.float32)
    return seen.astype(np.float32), labels[index], camera_position(points, direction)


def make_view(dense_points, dense_labels, count: int, partial: bool, rng: np.random.Generator,
              rotate: bool = True, normals: bool = False) -> tuple:
    """Return a normalized (count, 3) cloud and its labels, full or partial, optionally rotated.

    With ``normals`` also its (count, 3) normals, estimated as the segmenter does at inference: on a
    cloud of ``NORMAL_CLOUD_FACTOR * count`` points in metres (towards the camera for a single view),
    of which ``count`` are kept.
    """
    points, labels, camera = dense_points, dense_labels, None
    if partial:
        points, labels, camera = partial_view_from(points, labels, rng)
    estimated = None
    if normals:
        from dexgrasp_hands.objects import estimate_normals
        points, labels = resample(points, labels, NORMAL_CLOUD_FACTOR * count, rng)
        estimated = estimate_normals(points, viewpoint=camera)
        keep = rng.choice(len(points), count, replace=False)
        points, labels, estimated = points[keep], labels[keep], estimated[keep]
    else:
        points, labels = resample(points, labels, count, rng)
    if rotate:
        rotation = random_rotation(rng)
        points = points @ rotation.T
        estimated = None if estimated is None else estimated @ rotation.T
    points, _, _ = normalize_cloud(points)
    return (points, labels) if estimated is None else (points, labels, estimated.astype(np.float32))
