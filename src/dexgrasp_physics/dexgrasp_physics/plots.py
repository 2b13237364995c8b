"""PNG of one grasp: before and after refinement, and the object's path in each test direction."""
import numpy as np
import torch

from dexgrasp_hands import render

from .params import TEST_DIRECTIONS


def grasp_figure(path, hand_model, object_mesh, initial_config, refined_config, trajectory, title='',
                 threshold_m=0.02) -> None:
    """Write the before/after panels and the displacement-over-time panel of one grasp."""
    figure, axes = render.new_figure(3)
    for ax, config, name in ((axes[0], initial_config, 'as given'), (axes[1], refined_config, 'refined')):
        render.draw_hand(ax, hand_model, torch.as_tensor(config[None], dtype=hand_model.dtype),
                         object_mesh=object_mesh, title=f'{title} {name}', show_points=False)
    axes[2].remove()
    ax = figure.add_subplot(1, 3, 3)
    if trajectory is not None:
        steps = np.arange(trajectory.shape[1])
        start = trajectory[:, :1]
        for direction, path_m in zip(TEST_DIRECTIONS, trajectory):
            ax.plot(steps, np.linalg.norm(path_m - start[0], axis=1) * 100, label=direction)
    ax.axhline(threshold_m * 100, color='k', linestyle='--', linewidth=1, label='threshold')
    ax.set_xlabel('control step (1/60 s)')
    ax.set_ylabel('object displacement (cm)')
    ax.set_yscale('symlog', linthresh=1.0)
    ax.legend(fontsize=7)
    ax.set_title('six-direction test', fontsize=9)
    render.save_figure(figure, path)
