"""Heat-map pictures of per-point affordance scores."""
from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    return plt


def draw_heatmap(axes_row, points: np.ndarray, scores: np.ndarray, title: str = ''):
    """Draw three orthographic views (xy, xz, yz) of points coloured by score into three axes."""
    order = np.argsort(scores)  # high scores drawn last, on top
    for axis, (a, b) in zip(axes_row, [(0, 1), (0, 2), (1, 2)]):
        image = axis.scatter(points[order, a], points[order, b], c=scores[order], s=2, cmap='inferno',
                             vmin=0.0, vmax=1.0)
        axis.set_aspect('equal')
        axis.set_xlabel(f'{"xyz"[a]} (m)')
        axis.set_ylabel(f'{"xyz"[b]} (m)')
    axes_row[1].set_title(title, fontsize=9)  # over the middle view: long titles stay readable
    return image


def save_heatmap(points: np.ndarray, scores: np.ndarray, path: Path, title: str = ''):
    """Write a PNG with three views of the cloud coloured by affordance score (0..1)."""
    plt = _pyplot()
    figure, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    image = draw_heatmap(axes, np.asarray(points), np.asarray(scores))
    figure.suptitle(title, fontsize=10)
    figure.colorbar(image, ax=list(axes), label='affordance score', shrink=0.8)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)


def save_heatmap_grid(rows, path: Path):
    """Write one PNG with a heat-map row per ``(points, scores, title)``."""
    plt = _pyplot()
    figure, axes = plt.subplots(len(rows), 3, figsize=(13, 3.6 * len(rows)), squeeze=False)
    image = None
    for axes_row, (points, scores, title) in zip(axes, rows):
        image = draw_heatmap(axes_row, np.asarray(points), np.asarray(scores), title)
    if image is not None:
        figure.colorbar(image, ax=axes.ravel().tolist(), label='affordance score', shrink=0.6)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=70)
    plt.close(figure)
