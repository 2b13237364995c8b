"""A depth camera of our own: single views of any mesh, as a real sensor would return them.

``render_depth_view(mesh, look_at(eye, target), PinholeIntrinsics(...), DepthNoise(...))`` casts one ray per
pixel (Open3D ``RaycastingScene``) from a pinhole camera and returns a ``DepthView``: the organized cloud
(H x W x 3, NaN where nothing was measured) in the camera's optical frame (x right, y down, z forward, as
ROS ``*_optical_frame``s), the camera pose in the mesh's frame, and what each pixel saw. The noise model
is a structured-light / time-of-flight sensor's in small: Gaussian depth noise growing with the square of the
depth, random dropouts, dropouts at grazing incidence (where real sensors lose the return), and a few
outliers pushed along their rays. A table plane under the object can be added, as a camera sees it.

``DepthView.points(frame=..., organized=...)`` gives the cloud in the camera or mesh frame, organized or as
(N, 3) finite points; ``DepthView.to_msg(...)`` gives a PointCloud2 (``cloud_msgs.xyz_to_cloud``).
``remove_dominant_plane`` crops a table plane out of a cloud (Open3D RANSAC ``segment_plane``).
"""
from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
import trimesh

from .cloud_msgs import xyz_to_cloud

NOTHING, OBJECT, TABLE = 0, 1, 2          # what a pixel saw (DepthView.labels)
ONE_SIDE_TOLERANCE = 0.05                 # a table: at most this share of off-plane points below it
TABLE_EXTENT_RATIO = 1.5                  # and it spans more than the object on it


@dataclass(frozen=True)
class PinholeIntrinsics:
    """A pinhole camera: image size in pixels, focal lengths and principal point in pixels."""

    width: int = 160
    height: int = 120
    fx: float = 140.0
    fy: float = 140.0
    cx: float = 80.0
    cy: float = 60.0

    @classmethod
    def from_fov(cls, width: int, height: int, horizontal_fov_deg: float) -> 'PinholeIntrinsics':
        """Square pixels, principal point at the image centre, the given horizontal field of view."""
        focal = width / 2 / np.tan(np.radians(horizontal_fov_deg) / 2)
        return cls(width, height, focal, focal, width / 2, height / 2)

    @property
    def matrix(self) -> np.ndarray:
        """Return the 3 x 3 camera matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    def pixel_rays(self) -> np.ndarray:
        """Ray directions (H, W, 3) in the optical frame through the pixel centres, with z = 1 (depth)."""
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)


@dataclass(frozen=True)
class DepthNoise:
    """How far the measured depth is from the truth; all zero gives a perfect sensor (``DepthNoise.none()``).

    Defaults are in the range of an Intel RealSense D4xx / Kinect at half a metre: sigma = 1 mm + 2 mm/m^2
    z^2, 2 % random dropouts, no return beyond 75 degrees of incidence, 0.2 % outliers up to 5 cm along the
    ray.
    """

    sigma_m: float = 0.001
    sigma_per_m2: float = 0.002
    dropout_fraction: float = 0.02
    grazing_limit_deg: float = 75.0       # 90 keeps every return
    outlier_fraction: float = 0.002
    outlier_range_m: float = 0.05
    min_range_m: float = 0.1
    max_range_m: float = 3.0

    @classmethod
    def none(cls) -> 'DepthNoise':
        """Return a perfect sensor: exact depths, no dropouts, no outliers (range limits kept)."""
        return cls(0.0, 0.0, 0.0, 90.0, 0.0, 0.0)


@dataclass
class DepthView:
    """One depth image of a mesh, as an organized cloud in the camera's optical frame."""

    points_camera: np.ndarray           # (H, W, 3), NaN where nothing was measured
    labels: np.ndarray                  # (H, W) NOTHING / OBJECT / TABLE: what the ray hit (before noise)
    camera_pose: np.ndarray             # (4, 4) camera (optical frame) in the mesh's frame
    intrinsics: PinholeIntrinsics
    outliers: np.ndarray = field(default=None)   # (H, W) bool, pixels whose depth was made an outlier

    @property
    def valid(self) -> np.ndarray:
        """Return (H, W) bool: the pixels with a measurement."""
        return np.isfinite(self.points_camera).all(axis=-1)

    @property
    def eye(self) -> np.ndarray:
        """Return the camera's position in the mesh's frame (the viewpoint of the cloud)."""
        return self.camera_pose[:3, 3].copy()

    def points(self, frame: str = 'camera', organized: bool = False,
               labels: tuple = (OBJECT, TABLE)) -> np.ndarray:
        """Return the measured points in ``frame`` ('camera' or 'object', the mesh's frame).

        ``organized``: (H, W, 3) with NaN where nothing was measured (or the pixel saw something not in
        ``labels``); otherwise (N, 3), finite points only, in row-major pixel order.
        """
        if frame not in ('camera', 'object'):
            raise ValueError(f'frame {frame!r}; expected "camera" or "object"')
        points = self.points_camera.copy()
        points[~np.isin(self.labels, labels)] = np.nan
        if frame == 'object':
            points = points @ self.camera_pose[:3, :3].T + self.camera_pose[:3, 3]
        if organized:
            return points
        flat = points.reshape(-1, 3)
        return flat[np.isfinite(flat).all(axis=1)]

    def to_msg(self, frame: str = 'camera', organized: bool = False, header=None,
               labels: tuple = (OBJECT, TABLE)):
        """Return a float32 PointCloud2 of ``points(frame, organized)``; organized: height H, NaN kept."""
        points = self.points(frame, organized, labels)
        msg = xyz_to_cloud(points.reshape(-1, 3), header)
        if organized:       # xyz_to_cloud packs row-major: the same bytes are an H x W image
            msg.height, msg.width = self.intrinsics.height, self.intrinsics.width
            msg.row_step = msg.point_step * msg.width
            msg.is_dense = bool(np.isfinite(points).all())
        return msg


def look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Return the pose (4, 4) of a camera at ``eye`` looking at ``target`` (optical: z ahead, y down)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    forward = target - eye
    if np.linalg.norm(forward) < 1e-9:
        raise ValueError('camera eye and target coincide; the viewing direction is undefined')
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-6:          # looking along "up": any perpendicular will do
        right = np.cross(forward, [1.0, 0.0, 0.0] if abs(forward[0]) < 0.9 else [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([right, down, forward], axis=1)
    pose[:3, 3] = eye
    return pose


def orbit_eye(azimuth_deg: float, elevation_deg: float, distance_m: float,
              target=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Return a viewpoint on a sphere around ``target``: azimuth about +z from +x, elevation above xy."""
    azimuth, elevation = np.radians(azimuth_deg), np.radians(elevation_deg)
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                          np.sin(elevation)])
    return np.asarray(target, dtype=np.float64) + distance_m * direction


# The benchmarks' camera (crosscheck_reconstruction, evaluate_sampler --clouds single-view): a 160 x 120
# depth sensor with a 60 degree field of view, half a metre from the object, 30 degrees above it.
BENCHMARK_FOV_DEG = 60.0
BENCHMARK_INTRINSICS = PinholeIntrinsics.from_fov(160, 120, BENCHMARK_FOV_DEG)
BENCHMARK_VIEW_DISTANCE_M, BENCHMARK_VIEW_ELEVATION_DEG = 0.5, 30.0


def benchmark_view(mesh: trimesh.Trimesh, azimuth_deg: float, seed: int = 0,
                   intrinsics: PinholeIntrinsics = BENCHMARK_INTRINSICS,
                   elevation_deg: float | None = None) -> 'DepthView':
    """Return one noisy view of ``mesh`` by the benchmarks' camera, from ``azimuth_deg`` about +z.

    ``elevation_deg`` above the xy plane; default ``BENCHMARK_VIEW_ELEVATION_DEG``.
    """
    elevation = BENCHMARK_VIEW_ELEVATION_DEG if elevation_deg is None else elevation_deg
    eye = orbit_eye(azimuth_deg, elevation, BENCHMARK_VIEW_DISTANCE_M)
    return render_depth_view(mesh, look_at(eye), intrinsics, DepthNoise(), seed=seed)


def _table_triangles(mesh: trimesh.Trimesh, half_size_m: float) -> tuple:
    """Return a square (2 triangles) in the plane of the mesh's lowest z, half_size_m around its middle."""
    low = mesh.bounds[0, 2]
    cx, cy = mesh.bounds.mean(axis=0)[:2]
    s = half_size_m
    vertices = np.array([[cx - s, cy - s, low], [cx + s, cy - s, low], [cx + s, cy + s, low],
                         [cx - s, cy + s, low]])
    return vertices, np.array([[0, 1, 2], [0, 2, 3]])


def render_depth_view(mesh: trimesh.Trimesh, camera_pose: np.ndarray,
                      intrinsics: PinholeIntrinsics = PinholeIntrinsics(),
                      noise: DepthNoise = DepthNoise(), table: bool = False, table_half_size_m: float = 0.5,
                      seed: int = 0) -> DepthView:
    """Render one noisy depth view of ``mesh`` from ``camera_pose`` (4 x 4, camera in the mesh frame).

    ``table``: a horizontal square under the mesh (at its lowest z), seen and measured like the object.
    """
    camera_pose = np.asarray(camera_pose, dtype=np.float64)
    if camera_pose.shape != (4, 4) or not np.isfinite(camera_pose).all():
        raise ValueError(f'camera pose must be a finite 4 x 4 matrix; got shape {camera_pose.shape}')
    if len(mesh.faces) == 0:
        raise ValueError('mesh has no faces; nothing to see')
    rng = np.random.default_rng(seed)
    scene = o3d.t.geometry.RaycastingScene()
    object_id = scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32),
                                    np.asarray(mesh.faces, dtype=np.uint32))
    if table:
        table_vertices, table_faces = _table_triangles(mesh, table_half_size_m)
        scene.add_triangles(table_vertices.astype(np.float32), table_faces.astype(np.uint32))
    directions_camera = intrinsics.pixel_rays()                          # (H, W, 3), z = 1
    rotation = camera_pose[:3, :3]
    directions = directions_camera @ rotation.T
    origins = np.broadcast_to(camera_pose[:3, 3], directions.shape)
    rays = np.concatenate([origins, directions], axis=-1).astype(np.float32)
    hits = scene.cast_rays(o3d.core.Tensor(rays))
    depth = hits['t_hit'].numpy().astype(np.float64)                     # = z in the optical frame
    geometry = hits['geometry_ids'].numpy()
    hit = np.isfinite(depth)
    labels = np.where(hit, np.where(geometry == object_id, OBJECT, TABLE), NOTHING).astype(np.uint8)

    # Grazing incidence: the angle between the ray and the surface normal.
    normals = hits['primitive_normals'].numpy().astype(np.float64)
    unit_rays = directions / np.linalg.norm(directions, axis=-1, keepdims=True)
    cosine = np.abs((normals * unit_rays).sum(-1))
    measured = hit & (cosine >= np.cos(np.radians(noise.grazing_limit_deg)) - 1e-9)
    measured &= rng.random(depth.shape) >= noise.dropout_fraction
    sigma = noise.sigma_m + noise.sigma_per_m2 * np.where(hit, depth, 0.0) ** 2
    depth = depth + rng.standard_normal(depth.shape) * sigma
    outliers = measured & (rng.random(depth.shape) < noise.outlier_fraction)
    depth[outliers] += rng.uniform(-noise.outlier_range_m, noise.outlier_range_m, int(outliers.sum()))
    measured &= (depth >= noise.min_range_m) & (depth <= noise.max_range_m)
    points = directions_camera * np.where(measured, depth, np.nan)[..., None]
    return DepthView(points, labels, camera_pose, intrinsics, outliers & measured)


def remove_dominant_plane(points: np.ndarray, distance_m: float = 0.004, min_fraction: float = 0.2,
                          seed: int = 0) -> tuple:
    """Crop the dominant plane (a table) out of a cloud (N, 3); return (remaining points, plane or None).

    The plane (a, b, c, d with a x + b y + c z + d = 0, unit normal) is removed when it holds at least
    ``min_fraction`` of the points (RANSAC, ``distance_m`` inlier band) and all but 5 % of the others lie
    on one side of it (a table carries the object; a plane through an object has points on both sides),
    and it spans 1.5 times the rest of the cloud (a flat face of the object does not). Points within 1.5
    band widths of the plane go with it, so the rim of noisy table points does not stay as an object part.
    NaN rows are dropped first.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) < 3:
        return points, None
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    o3d.utility.random.seed(seed)
    plane, inliers = cloud.segment_plane(distance_threshold=distance_m, ransac_n=3, num_iterations=200)
    if len(inliers) < min_fraction * len(points):
        return points, None
    plane = np.asarray(plane, dtype=np.float64)
    plane /= np.linalg.norm(plane[:3])
    distance = points @ plane[:3] + plane[3]
    # A table has the object on one side; a plane through an object (a sphere's cap) has points on both.
    off = np.abs(distance) > 1.5 * distance_m
    above = float((distance[off] > 0).mean()) if off.any() else 1.0
    if min(above, 1 - above) > ONE_SIDE_TOLERANCE or not off.any():
        return points, None
    inlier_extent = np.ptp(points[np.abs(distance) <= distance_m], axis=0).max()
    if inlier_extent < TABLE_EXTENT_RATIO * np.ptp(points[off], axis=0).max():
        return points, None          # a flat face of the object itself (a sphere's front), not a table
    side = 1.0 if above >= 0.5 else -1.0
    return points[off & (np.sign(distance) == side)], plane
