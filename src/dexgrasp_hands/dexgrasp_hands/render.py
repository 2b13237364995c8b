"""PNG renders of hands (collision meshes + labelled point cloud), optionally beside an object."""
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
import numpy as np  # noqa: E402

FINGER_COLOURS = ('#7f7f7f', '#d62728', '#1f77b4', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b', '#e377c2',
                  '#17becf')
_MAX_FACES_PER_MESH = 400


def _decimated_faces(mesh) -> np.ndarray:
    """Return the triangles (F, 3, 3) of a mesh simplified to at most _MAX_FACES_PER_MESH (fast renders).

    Quadric decimation (Open3D) keeps a closed surface; keeping every k-th face of a scanned 16k-face
    mesh left scattered specks in which a lemon or a palm could not be seen.
    """
    if len(mesh.faces) <= _MAX_FACES_PER_MESH:
        return mesh.vertices[mesh.faces]
    import open3d as o3d
    simplified = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(mesh.vertices, float)),
                                           o3d.utility.Vector3iVector(np.asarray(mesh.faces, np.int32)))
    simplified = simplified.simplify_quadric_decimation(target_number_of_triangles=_MAX_FACES_PER_MESH)
    return np.asarray(simplified.vertices)[np.asarray(simplified.triangles)]


def set_equal_axes(ax, points: np.ndarray) -> None:
    """Give a 3-D axis equal scales around the points."""
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    radius = (points.max(axis=0) - points.min(axis=0)).max() / 2 + 1e-3
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - radius, c + radius)
    ax.set_box_aspect((1, 1, 1))


def _box_distance(points: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Distance of points (N, 3) to an axis-aligned box ``bounds`` (2, 3); 0 inside."""
    return np.linalg.norm(np.maximum(0.0, np.maximum(bounds[0] - points, points - bounds[1])), axis=-1)


def draw_hand(ax, hand_model, config, object_mesh=None, object_points=None, title=None, show_points=True,
              highlight=None, near_object_m=None) -> None:
    """Draw one configuration (1, 6 + dof) of a hand on a 3-D axis, with an optional object.

    ``highlight`` (M, 3) marks extra points (e.g. a contact region) in black. With ``near_object_m`` and an
    object mesh, links farther than that from the object's bounding box are left out (ShadowHand's
    forearm would otherwise shrink the grasp to a corner of the picture).
    """
    extent_points = []
    for mesh, label in hand_model.posed_meshes(config):
        if near_object_m is not None and object_mesh is not None:
            if _box_distance(mesh.vertices, object_mesh.bounds).min() > near_object_m:
                continue
        faces = _decimated_faces(mesh)
        ax.add_collection3d(Poly3DCollection(faces, facecolor=FINGER_COLOURS[label], alpha=0.25,
                                             edgecolor='none'))
        extent_points.append(mesh.vertices)
    if show_points:
        cloud = hand_model.surface_cloud(config)
        points = cloud.points[0].detach().cpu().numpy()
        labels = cloud.finger_labels.cpu().numpy()
        ax.scatter(*points.T, c=[FINGER_COLOURS[label] for label in labels], s=2, depthshade=False)
    if object_mesh is not None:
        ax.add_collection3d(Poly3DCollection(_decimated_faces(object_mesh), facecolor='#bcbd22', alpha=0.35,
                                             edgecolor='none'))
        extent_points.append(object_mesh.vertices)
    if object_points is not None:
        ax.scatter(*np.asarray(object_points).T, c='#bcbd22', s=1, alpha=0.6, depthshade=False)
        extent_points.append(np.asarray(object_points))
    if highlight is not None and len(highlight):
        ax.scatter(*np.asarray(highlight).T, c='k', s=4, depthshade=False)
    set_equal_axes(ax, np.concatenate(extent_points))
    ax.set_xlabel('x')
    ax.set_ylabel('y')
    ax.set_zlabel('z')
    ax.tick_params(labelsize=6)
    if title:
        ax.set_title(title, fontsize=9)


def legend_text(hand_model) -> str:
    """Return 'label: finger' lines for a hand."""
    names = hand_model.spec.finger_names
    return ', '.join(f'{label} {name}' for label, name in enumerate(names))


def save_figure(figure, path) -> None:
    """Write a figure as PNG and close it."""
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def new_figure(n_panels: int, panel_size: float = 4.0):
    """Return (figure, [3-D axes]) with n_panels side by side."""
    figure = plt.figure(figsize=(panel_size * n_panels, panel_size + 0.6))
    axes = [figure.add_subplot(1, n_panels, i + 1, projection='3d') for i in range(n_panels)]
    return figure, axes
