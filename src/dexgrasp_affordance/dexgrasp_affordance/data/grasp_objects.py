"""make_grasp_objects: part-labelled household objects for the sampler's training (issue 30, issue 25).

The sampler trained on MultiDex's 48 objects and the other installed scans: no cup, few handles, no spout.
This writes procedural instances of the household families (mugs, teapots, kettles, pitchers, wine
glasses, bottles, knives, pans, ...) with their size varied, as meshes that ``dexgrasp_hands.objects``
loads by the name ``generated+<family>-<i>``, so that ``harvest_grasps`` and ``train_sampler`` use them
as any other object. Each mesh comes with the label of every face (``<name>.labels.npy``, into
``SEEN_LABELS``).

The instances come from a random stream of their own (``GRASP_OBJECT_STREAM``), so none is an
instance of the functional benchmark (``dexgrasp_selector.functional.procedural_object``) or of the
affordance network's evaluation split; a test checks it. The same command writes the same files.
"""
import argparse
import json
from pathlib import Path

import numpy as np

from ..labels import SEEN_LABELS
from .procedural import FAMILIES, make_object
from .shapes import labelled_union

GRASP_OBJECT_STREAM = 3030            # the seed sequence's first word: no other split draws from it
# Families a hand can hold; furniture, doors and laptops are left out.
GRASP_FAMILIES = ('mug', 'cup', 'bowl', 'vase', 'bottle', 'spray_bottle', 'pan', 'saucepan', 'kettle',
                  'teapot', 'pitcher', 'wine_glass', 'jar', 'knife', 'scissors', 'hammer', 'toothbrush',
                  'flashlight', 'squeeze_tube', 'ladle', 'spatula', 'screwdriver', 'headphones')
SCALE_RANGE = (0.85, 1.15)            # on top of each family's own randomized dimensions


def grasp_object(family: str, index: int) -> tuple:
    """Return (mesh, face labels) of training instance ``index`` of ``family``, scaled about its middle."""
    rng = np.random.default_rng([GRASP_OBJECT_STREAM, list(FAMILIES).index(family), index])
    mesh, labels = labelled_union(make_object(family, rng), SEEN_LABELS)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(rng.uniform(*SCALE_RANGE))
    return mesh, labels


def object_name(family: str, index: int) -> str:
    """Return the name the object registry knows the instance by."""
    return f'generated+{family}-{index}'


def write_grasp_objects(out: Path, families=GRASP_FAMILIES, per_family: int = 3) -> list:
    """Write every instance's mesh (PLY) and face labels under ``out``, and ``index.json``; return names."""
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for family in families:
        for index in range(per_family):
            mesh, labels = grasp_object(family, index)
            stem = f'{family}-{index}'
            mesh.export(out / f'{stem}.ply', encoding='binary')
            np.save(out / f'{stem}.labels.npy', labels.astype(np.uint8))
            names.append(object_name(family, index))
    index = {'command': f'make_grasp_objects --per-family {per_family}', 'stream': GRASP_OBJECT_STREAM,
             'scale_range': SCALE_RANGE, 'labels': list(SEEN_LABELS), 'objects': names}
    (out / 'index.json').write_text(json.dumps(index, indent=1) + '\n')
    return names


def main(argv=None) -> int:
    """Write the objects from the command line."""
    from dexgrasp_hands.objects import generated_objects_dir
    parser = argparse.ArgumentParser(prog='make_grasp_objects', description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, default=None,
                        help="default: dexgrasp_hands' objects/generated in the source tree")
    parser.add_argument('--per-family', type=int, default=3)
    parser.add_argument('--families', nargs='+', default=list(GRASP_FAMILIES), choices=sorted(FAMILIES))
    args = parser.parse_args(argv)
    out = args.out or generated_objects_dir(source_tree=True)
    names = write_grasp_objects(out, args.families, args.per_family)
    print(f'wrote {len(names)} objects to {out}')
    return 0


if __name__ == '__main__':
    import sys
    sys.exit(main())
