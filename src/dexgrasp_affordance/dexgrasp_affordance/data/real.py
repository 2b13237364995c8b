"""Rule-based affordance labels for ContactDB meshes with clear functional parts.

Each rule reads the mesh in its own frame (metres, as shipped in ``objects/contactdb``) and labels
points by region: coordinates along the object's long axis, distance from a revolution axis, and,
for containers, whether a point is open to the sky and inside the outer wall. The thresholds were read off
side views of each mesh; ``python -m dexgrasp_affordance.data.real --out DIR`` redraws those views
with the labels so a person can check them.
"""
import argparse
from pathlib import Path

import numpy as np
import trimesh

from ..labels import SEEN_LABELS

CONTACTDB = ('objects', 'contactdb')


def _binned_extreme(keys, values, bins, reduce):
    """Return, for every point, ``reduce`` of ``values`` over the points in its ``keys`` bin."""
    edges = np.linspace(keys.min(), keys.max() + 1e-9, bins + 1)
    which = np.clip(np.digitize(keys, edges) - 1, 0, bins - 1)
    table = np.array([reduce(values[which == b]) if (which == b).any() else np.nan for b in range(bins)])
    return table[which]


def _open_to_sky(mesh, points) -> np.ndarray:
    """Return True where a ray going straight up from the point leaves the mesh (seen from above)."""
    import open3d as o3d  # Open3D's raycaster: trimesh's needs rtree, which is not installed
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    rays = np.hstack([points + [0.0, 0.0, 1e-4], np.tile([0.0, 0.0, 1.0], (len(points), 1))])
    hits = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))['t_hit'].numpy()
    return ~np.isfinite(hits)


def _container(mesh, points, z_rim, z_bottom, wall, outer='wrap_grasp', center=None):
    """Label a z-up container around a vertical axis: rim, inside (contain), outside, bottom.

    The meshes are not all watertight and their normals are not reliable, so the inside is told
    by geometry: an inner-surface point is open to the sky (a ray up leaves the object) and lies a
    wall thickness inside the outer radius at its height.
    """
    if center is None:
        center = (points[:, :2].min(axis=0) + points[:, :2].max(axis=0)) / 2
    radius = np.linalg.norm(points[:, :2] - np.asarray(center), axis=1)
    z = points[:, 2]
    inside_outer = _binned_extreme(z, radius, 40, np.max) - radius > 0.6 * wall
    labels = np.full(len(points), outer, dtype=object)
    labels[inside_outer & _open_to_sky(mesh, points)] = 'contain'
    labels[z >= z_rim] = 'pourable'
    labels[z <= z_bottom] = 'none'
    return labels


def _mug(m, p):
    body = p[:, 0] <= 0.043
    labels = np.full(len(p), 'grasp', dtype=object)
    labels[body] = _container(m, p[body], z_rim=0.054, z_bottom=-0.047, wall=0.004, center=(-0.004, 0.0))
    return labels


def _cup(m, p):
    return _container(m, p, z_rim=0.048, z_bottom=-0.048, wall=0.003)


def _bowl(m, p):
    return _container(m, p, z_rim=0.033, z_bottom=-0.03, wall=0.003)


def _pan(m, p):
    body = p[:, 0] <= 0.062
    labels = np.full(len(p), 'grasp', dtype=object)
    labels[body] = _container(m, p[body], z_rim=0.02, z_bottom=-0.02, wall=0.003, outer='none',
                              center=(-0.01, 0.0))
    return labels


def _along(values, bands, default):
    """Label by intervals of one coordinate: bands = [(low, high, label), ...], later bands win."""
    labels = np.full(len(values), default, dtype=object)
    for low, high, label in bands:
        labels[(values >= low) & (values < high)] = label
    return labels


def _knife(m, p):
    return _along(p[:, 1], [(-1, -0.03, 'grasp'), (0.085, 1, 'stab')], 'cut')


def _scissors(m, p):
    return _along(p[:, 1], [(-0.008, 1, 'grasp'), (-1, -0.02, 'cut'), (-1, -0.06, 'stab')], 'none')


def _toothbrush(m, p):
    return _along(p[:, 0], [(-1, -0.045, 'none')], 'grasp')


def _hammer(m, p):
    return _along(p[:, 0], [(-1, -0.055, 'none')], 'grasp')


def _water_bottle(m, p):
    return _along(p[:, 2], [(0.064, 1, 'openable'), (0.04, 0.064, 'pourable'), (-1, -0.057, 'none')],
                  'wrap_grasp')


def _flashlight(m, p):
    labels = _along(p[:, 2], [(-1, -0.03, 'none'), (0.07, 1, 'openable')], 'wrap_grasp')
    labels[(p[:, 1] > 0.012) & (p[:, 2] > -0.03) & (p[:, 2] < 0.0)] = 'press'
    return labels


def _door_knob(m, p):
    return _along(p[:, 2], [(0.012, 1, 'openable')], 'none')


def _toothpaste(m, p):
    return _along(p[:, 0], [(0.085, 1, 'openable'), (-1, -0.09, 'none')], 'press')


REAL_RULES = {
    'mug': _mug, 'cup': _cup, 'bowl': _bowl, 'pan': _pan, 'knife': _knife, 'scissors': _scissors,
    'toothbrush': _toothbrush, 'hammer': _hammer, 'water_bottle': _water_bottle,
    'flashlight': _flashlight, 'door_knob': _door_knob, 'toothpaste': _toothpaste,
}


def contactdb_mesh_path(name: str) -> Path:
    """Return the STL of a ContactDB object (``mug`` or ``contactdb+mug``) from the shared assets."""
    from dexgrasp_hands.assets import asset_path
    name = name.split('+', 1)[-1]
    return asset_path(*CONTACTDB, f'{name}.stl')


def load_contactdb(name: str) -> trimesh.Trimesh:
    """Load a ContactDB mesh (metres, its own frame)."""
    mesh = trimesh.load(contactdb_mesh_path(name), force='mesh')
    return mesh


def sample_real(name: str, count: int, rng: np.random.Generator) -> tuple:
    """Sample ``count`` surface points of a labelled ContactDB object; return (points, label indices)."""
    name = name.split('+', 1)[-1]
    if name not in REAL_RULES:
        raise KeyError(f'no affordance rules for ContactDB object {name!r}; have {sorted(REAL_RULES)}')
    mesh = load_contactdb(name)
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=rng)
    names = REAL_RULES[name](mesh, points)
    index = {label: i for i, label in enumerate(SEEN_LABELS)}
    return points.astype(np.float32), np.array([index[label] for label in names], dtype=np.int64)


def draw_rules(out_dir: Path, names=None):
    """Write one PNG per object: three side views coloured by rule label."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    out_dir.mkdir(parents=True, exist_ok=True)
    colours = plt.get_cmap('tab20')
    for name in names or sorted(REAL_RULES):
        points, labels = sample_real(name, 6000, np.random.default_rng(0))
        figure, axes = plt.subplots(1, 3, figsize=(12, 4))
        order = np.random.default_rng(1).permutation(len(points))  # no label hides another
        for axis, (a, b) in zip(axes, [(0, 1), (0, 2), (1, 2)]):
            axis.scatter(points[order, a], points[order, b], s=1, color=colours(labels[order] % 20))
            axis.set_aspect('equal')
            axis.set_xlabel('xyz'[a])
            axis.set_ylabel('xyz'[b])
        for label in np.unique(labels):
            axes[0].scatter([], [], s=8, color=colours(label % 20), label=SEEN_LABELS[label])
        axes[0].legend(markerscale=8, fontsize=8)
        figure.suptitle(f'contactdb+{name}: rule labels')
        figure.tight_layout()
        figure.savefig(out_dir / f'rules_{name}.png', dpi=70)
        plt.close(figure)


def main(argv=None):
    """Draw the rule labels of the ContactDB objects for inspection."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, required=True, help='folder for the PNGs')
    parser.add_argument('names', nargs='*', help='objects (default: all with rules)')
    args = parser.parse_args(argv)
    draw_rules(args.out, args.names)


if __name__ == '__main__':
    main()
