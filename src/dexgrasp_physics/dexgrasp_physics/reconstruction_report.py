"""reconstruction_chamfer: how far meshes reconstructed from clouds lie from the true meshes.

    reconstruction_chamfer [--points 2048] [--objects contactdb+apple ...]   (default: the 10 test objects)

Each object's true mesh is sampled into a cloud (Poisson disk, as a fused depth scan would give), a mesh is
reconstructed from the cloud alone, and the symmetric Chamfer distance (mm) to the true mesh is printed.
"""
import argparse
import time

import numpy as np

from dexgrasp_hands.objects import load_object, multidex_split, sample_object_cloud

from .reconstruction import chamfer_mm, reconstruct_mesh


def main(argv=None) -> int:
    """Entry point of ``reconstruction_chamfer``."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--points', type=int, default=2048)
    parser.add_argument('--objects', nargs='+', default=None)
    args = parser.parse_args(argv)
    names = args.objects or multidex_split()['test']
    distances = []
    print(f'{"object":28} {"chamfer_mm":>10} {"method":>18} {"volume_err_%":>12} {"seconds":>8}')
    for name in names:
        truth = load_object(name).mesh
        cloud = sample_object_cloud(truth, args.points, seed=0).points
        started = time.perf_counter()
        mesh, method = reconstruct_mesh(cloud)
        elapsed = time.perf_counter() - started
        distances.append(chamfer_mm(mesh, truth))
        volume_error = (mesh.volume / truth.volume - 1) * 100 if truth.is_watertight else float('nan')
        print(f'{name:28} {distances[-1]:10.2f} {method:>18} {volume_error:12.1f} {elapsed:8.2f}', flush=True)
    print(f'mean Chamfer {np.mean(distances):.2f} mm, max {np.max(distances):.2f} mm over {len(names)} '
          'objects '
          f'({args.points}-point clouds)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
