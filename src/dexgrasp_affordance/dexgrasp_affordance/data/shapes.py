"""Labelled mesh parts: lathe profiles, swept tubes, boxes, prisms, ellipsoids.

A part is a ``(trimesh.Trimesh, label)`` pair in metres; an object is a list of parts. Sampling the
union keeps each point's part label, so labels are exact by construction.
"""
import numpy as np
import trimesh

Part = tuple  # (trimesh.Trimesh, str)


def lathe(profile_rz, label: str, sections: int = 40) -> Part:
    """Revolve an (r, z) polyline about +z; open profiles make open shells (cup walls, rims)."""
    profile = np.asarray(profile_rz, dtype=np.float64)
    return trimesh.creation.revolve(profile, sections=sections), label


def lathe_parts(segments, sections: int = 40) -> list:
    """Revolve consecutive labelled polylines ``[(points, label), ...]`` into one part each."""
    return [lathe(points, label, sections) for points, label in segments]


def tube(path_xyz, radius: float, label: str, sides: int = 12) -> Part:
    """Sweep a circle of ``radius`` along a 3-D polyline (handles, spouts, loops, headbands)."""
    path = np.asarray(path_xyz, dtype=np.float64)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True) + 1e-12
    helper = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    rings = []
    normal = np.cross(tangents[0], helper)
    for point, tangent in zip(path, tangents):
        # Project the previous normal onto the new cross-section: a twist-free frame along the path.
        normal = normal - tangent * np.dot(normal, tangent)
        normal /= np.linalg.norm(normal) + 1e-12
        binormal = np.cross(tangent, normal)
        angles = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
        rings.append(point + radius * (np.cos(angles)[:, None] * normal + np.sin(angles)[:, None] * binormal))
    vertices = np.concatenate(rings)
    faces = []
    for i in range(len(path) - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            c, d = a + sides, b + sides
            faces += [[a, b, d], [a, d, c]]
    return trimesh.Trimesh(vertices, np.asarray(faces), process=False), label


def arc(center, radius: float, start_deg: float, end_deg: float, plane: str = 'xz', steps: int = 24):
    """Return points of a circular arc in a coordinate plane (for handles and loops)."""
    angles = np.radians(np.linspace(start_deg, end_deg, steps))
    a, b = radius * np.cos(angles), radius * np.sin(angles)
    zeros = np.zeros_like(a)
    axes = {'xz': (a, zeros, b), 'xy': (a, b, zeros), 'yz': (zeros, a, b)}[plane]
    return np.asarray(center, dtype=np.float64) + np.stack(axes, axis=-1)


def box(extents, center, label: str, rotation=None) -> Part:
    """Return an axis-aligned (optionally rotated) box part."""
    transform = np.eye(4)
    if rotation is not None:
        transform[:3, :3] = rotation
    transform[:3, 3] = center
    return trimesh.creation.box(extents=extents, transform=transform), label


def cylinder(radius: float, height: float, center, label: str, axis: str = 'z') -> Part:
    """Return a closed cylinder along a coordinate axis."""
    transform = np.eye(4)
    if axis == 'x':
        transform[:3, :3] = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])[:3, :3]
    elif axis == 'y':
        transform[:3, :3] = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])[:3, :3]
    transform[:3, 3] = center
    return trimesh.creation.cylinder(radius=radius, height=height, sections=24, transform=transform), label


def ellipsoid(radii, center, label: str) -> Part:
    """Return an ellipsoid part (knobs, ear cups, bulbs)."""
    mesh = trimesh.creation.icosphere(subdivisions=2)
    mesh.apply_scale(radii)
    mesh.apply_translation(center)
    return mesh, label


def prism(outline_xy, thickness: float, label: str, z_center: float = 0.0) -> Part:
    """Extrude a star-shaped 2-D outline (fan-triangulated from its centroid) along z (blades)."""
    outline = np.asarray(outline_xy, dtype=np.float64)
    center = outline.mean(axis=0)
    vertices = np.vstack([center, outline])
    n = len(outline)
    faces = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    mesh = trimesh.creation.extrude_triangulation(vertices, faces, height=thickness)
    mesh.apply_translation([0.0, 0.0, z_center - thickness / 2])
    return mesh, label


def labelled_union(parts, labels) -> tuple:
    """Return (one mesh of all parts, the label index of each of its faces, into ``labels``)."""
    label_index = {name: i for i, name in enumerate(labels)}
    face_label = np.concatenate([np.full(len(mesh.faces), label_index[label]) for mesh, label in parts])
    return trimesh.util.concatenate([mesh for mesh, _ in parts]), face_label


def sample_parts(parts, count: int, rng: np.random.Generator, labels) -> tuple:
    """Area-uniform surface sample of the union of parts: (count, 3) points and label indices."""
    union, face_label = labelled_union(parts, labels)
    points, faces = trimesh.sample.sample_surface(union, count, seed=rng)
    return points.astype(np.float32), face_label[faces].astype(np.int64)
