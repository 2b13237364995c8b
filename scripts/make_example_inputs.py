"""Regenerate the shipped example inputs: the procedural mug cloud and the example rosbag2 bag.

Run in the workspace environment (source scripts/env.sh):  python scripts/make_example_inputs.py
"""
from pathlib import Path
import shutil

import fpsample
import numpy as np

from dexgrasp_affordance.data.dataset import procedural_object
from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_selector.bags import example_records, write_bag

EXAMPLES = Path(__file__).resolve().parents[1] / 'src' / 'dexgrasp_selector' / 'examples'
SEED = [2026, 7, 0]


def main():
    """Write examples/mug.npz (2048 FPS points, metres, centred) and examples/inputs_bag/."""
    points, labels = procedural_object('mug', SEED)
    index = fpsample.bucket_fps_kdline_sampling(points.astype(np.float32), 2048, h=7)
    cloud = points[index].astype(np.float32)
    cloud -= (cloud.max(axis=0) + cloud.min(axis=0)) / 2
    part_labels = np.array(SEEN_LABELS)[labels[index]]
    np.savez_compressed(EXAMPLES / 'mug.npz', points=cloud, part_labels=part_labels,
                        description=f'procedural mug (dexgrasp_affordance generator, family mug, '
                                    f'seed {SEED}), 2048 FPS points, metres, centred')
    bag = EXAMPLES / 'inputs_bag'
    shutil.rmtree(bag, ignore_errors=True)
    write_bag(bag, example_records(cloud))
    print(f'wrote {EXAMPLES / "mug.npz"} and {bag}')


if __name__ == '__main__':
    main()
