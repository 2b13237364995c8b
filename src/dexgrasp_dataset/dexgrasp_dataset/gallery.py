"""PNG gallery of a shard: the lowest-energy grasps of one hand on one object."""
from pathlib import Path

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.objects import load_object
from dexgrasp_hands.render import draw_hand, new_figure, save_figure

from .synthesis import cached_hand_model


def render_gallery(grasps: GraspSet, path, n_panels: int = 4) -> Path:
    """Draw the ``n_panels`` lowest-energy grasps with the object mesh; write a PNG."""
    model = cached_hand_model(grasps.hand, 1024)
    mesh = load_object(grasps.object_name).mesh
    order = np.argsort(grasps.extras['energy'])[:n_panels]
    figure, axes = new_figure(len(order))
    for ax, i in zip(axes, order):
        config = model.config_from_grasp_set(grasps.subset([i]))
        extras = grasps.extras
        status = 'unvalidated'
        if extras['physics_validated'][i]:
            status = 'valid' if extras['valid'][i] else 'invalid'
        title = (f'{grasps.hand} / {grasps.object_name}\nE={extras["energy"][i]:.2f} '
                 f'd={1000 * extras["contact_distance_m"][i]:.1f}mm '
                 f'pen={1000 * extras["penetration_m"][i]:.1f}mm {status}')
        draw_hand(ax, model, config, object_mesh=mesh, title=title, show_points=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(figure, path)
    return path
