"""Regenerate the shipped example inputs: the procedural mug cloud, one camera view of it, the example bag.

Run in the workspace environment (source scripts/env.sh):  python scripts/make_example_inputs.py
``--meshes-only`` adds the true mesh (``mesh_vertices``, ``mesh_faces``, in the points' frame) to the
existing example files and changes nothing else (the full cloud's FPS starts at a random point, so a
full regeneration gives other points).
"""
import sys
from pathlib import Path
import shutil

import fpsample
import numpy as np
from scipy.spatial import cKDTree
import trimesh

from dexgrasp_affordance.data.dataset import procedural_object, procedural_parts
from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_hands.camera import DepthNoise, look_at, orbit_eye, PinholeIntrinsics, render_depth_view
from dexgrasp_selector.bags import example_records, write_bag

EXAMPLES = Path(__file__).resolve().parents[1] / 'src' / 'dexgrasp_selector' / 'examples'
SEED = [2026, 7, 0]
CAMERA = dict(azimuth_deg=35.0, elevation_deg=35.0, distance_m=0.4)   # a robot's head camera, above and aside


def main():
    """Write examples/mug.npz (2048 FPS points, metres, centred), mug_single_view.npz and inputs_bag/."""
    points, labels = procedural_object('mug', SEED)
    index, centre = _shipped_index(points)
    cloud = (points[index] - centre).astype(np.float32)
    part_labels = np.array(SEEN_LABELS)[labels[index]]
    np.savez_compressed(EXAMPLES / 'mug.npz', points=cloud, part_labels=part_labels,
                        description=f'procedural mug (dexgrasp_affordance generator, family mug, '
                                    f'seed {SEED}), 2048 FPS points, metres, centred')
    bag = EXAMPLES / 'inputs_bag'
    shutil.rmtree(bag, ignore_errors=True)
    write_bag(bag, example_records(cloud))
    write_single_view()
    add_true_meshes()
    print(f'wrote {EXAMPLES / "mug.npz"}, {EXAMPLES / "mug_single_view.npz"} and {bag}')


def _centred_mesh() -> tuple:
    """Return the shipped mug's mesh in mug.npz's frame, its dense points, labels, the centre taken off."""
    parts, points, labels = procedural_parts('mug', SEED)     # procedural_object('mug', SEED), mesh kept
    # mug.npz is centred on its FPS points' bounding box, and FPS starts at a random point: the dense
    # surface's bounding box is the same centre within a fraction of a millimetre, and always the same.
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    mesh = trimesh.util.concatenate([part for part, _ in parts])
    mesh.apply_translation(-centre)
    return mesh, points, labels, centre


def add_true_meshes() -> None:
    """Add the true mesh to mug.npz (its frame) and mug_single_view.npz (the camera's optical frame).

    run_graph then checks the planned grasp on it (issue 26: does a grasp planned from a camera cloud
    hold on the real object).
    """
    mesh = _centred_mesh()[0]
    for name in ('mug.npz', 'mug_single_view.npz'):
        path = EXAMPLES / name
        example = dict(np.load(path))
        in_frame = mesh.copy()
        if 'camera_pose' in example:                    # object frame -> camera frame
            in_frame.apply_transform(np.linalg.inv(example['camera_pose']))
        example['mesh_vertices'] = in_frame.vertices.astype(np.float32)
        example['mesh_faces'] = in_frame.faces.astype(np.int32)
        np.savez_compressed(path, **example)


def _shipped_index(points: np.ndarray) -> tuple:
    """(2048 FPS indices, their bounding box's centre) of the mug's dense surface points."""
    index = fpsample.bucket_fps_kdline_sampling(points.astype(np.float32), 2048, h=7)
    cloud = points[index].astype(np.float32)
    return index, (cloud.max(axis=0) + cloud.min(axis=0)) / 2


def write_single_view(path: Path = EXAMPLES / 'mug_single_view.npz') -> None:
    """Write ``path`` (examples/mug_single_view.npz): the shipped mug seen by one noisy depth camera.

    The points are in the camera's optical frame (the camera at the origin, as ``single_view: true``
    expects), ``part_labels`` are the true parts (nearest dense surface point), ``camera_pose`` places the
    camera in the frame of ``mug.npz``.
    """
    mesh, points, labels, centre = _centred_mesh()
    view = render_depth_view(mesh, look_at(orbit_eye(**CAMERA)), PinholeIntrinsics(), DepthNoise(), seed=0)
    seen = cKDTree(points - centre).query(view.points('object'))[1]
    np.savez_compressed(path, points=view.points('camera').astype(np.float32),
                        part_labels=np.array(SEEN_LABELS)[labels[seen]], camera_pose=view.camera_pose,
                        description=f'the shipped mug (seed {SEED}) seen by one depth camera '
                                    f'({CAMERA}, dexgrasp_hands.camera defaults), points in the camera\'s '
                                    'optical frame, metres')


if __name__ == '__main__':
    add_true_meshes() if '--meshes-only' in sys.argv[1:] else main()
