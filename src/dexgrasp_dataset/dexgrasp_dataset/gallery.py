"""PNG galleries: the lowest-energy grasps of a shard, or one grasp per object for the dataset report."""
from pathlib import Path

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.objects import load_object
from dexgrasp_hands.render import draw_hand, new_figure, save_figure

from .synthesis import cached_hand_model

NEAR_OBJECT_M = 0.05     # links farther than this from the object are not drawn (the ShadowHand's forearm)


def _status(extras: dict, i: int) -> str:
    if not extras['physics_validated'][i]:
        return 'unvalidated'
    return 'valid' if extras['valid'][i] else 'invalid'


def render_panels(panels: list, path) -> Path:
    """Draw each ``(grasps, index)`` of ``panels`` on its object, side by side; write a PNG."""
    figure, axes = new_figure(len(panels))
    for ax, (grasps, i) in zip(axes, panels):
        model = cached_hand_model(grasps.hand, 1024)
        extras = grasps.extras
        title = (f'{grasps.hand} / {grasps.object_name}\nE={extras["energy"][i]:.2f} '
                 f'd={1000 * extras["contact_distance_m"][i]:.1f}mm '
                 f'pen={1000 * extras["penetration_m"][i]:.1f}mm {_status(extras, i)}')
        draw_hand(ax, model, model.config_from_grasp_set(grasps.subset([i])),
                  object_mesh=load_object(grasps.object_name).mesh, title=title, show_points=False,
                  near_object_m=NEAR_OBJECT_M)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(figure, path)
    return path


def render_gallery(grasps: GraspSet, path, n_panels: int = 4) -> Path:
    """Draw the ``n_panels`` lowest-energy grasps of one shard with the object mesh; write a PNG."""
    order = np.argsort(grasps.extras['energy'])[:n_panels]
    return render_panels([(grasps, int(i)) for i in order], path)
