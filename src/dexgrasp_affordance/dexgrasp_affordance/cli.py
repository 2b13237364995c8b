"""Segment a ContactDB object or a cloud file for a text and write a PNG heat map.

Usage::

    segment_affordance contactdb+mug "hold it by the handle" --out out/mug_handle.png
    segment_affordance cloud.ply pour --out out/pour.png      # .ply/.pcd (Open3D) or .npy (N, 3)
"""
import argparse
import sys
from pathlib import Path

import numpy as np

from .segmenter import AffordanceSegmenter, SegmentationError


def load_cloud(source: str, count: int, seed: int = 0) -> np.ndarray:
    """Return (N, 3) points of a cloud file or a ContactDB object's surface (``contactdb+mug``)."""
    path = Path(source)
    if path.suffix == '.npy' and path.is_file():
        return np.load(path).astype(np.float32).reshape(-1, 3)
    if path.suffix in ('.ply', '.pcd', '.xyz') and path.is_file():
        import open3d as o3d
        cloud = o3d.io.read_point_cloud(str(path))
        if len(cloud.points) == 0:  # a mesh .ply: sample its surface
            mesh = o3d.io.read_triangle_mesh(str(path))
            cloud = mesh.sample_points_uniformly(count, seed=seed) if len(mesh.triangles) else cloud
        return np.asarray(cloud.points, dtype=np.float32)
    if path.suffix in ('.stl', '.obj') and path.is_file():
        import trimesh
        mesh = trimesh.load(path, force='mesh')
        return trimesh.sample.sample_surface(mesh, count, seed=seed)[0].astype(np.float32)
    from .data.real import load_contactdb
    import trimesh
    mesh = load_contactdb(source)
    return trimesh.sample.sample_surface(mesh, count, seed=seed)[0].astype(np.float32)


def main(argv=None) -> int:
    """Entry point of ``segment_affordance``; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('source', help='contactdb+<name>, <name>, or a .ply/.pcd/.npy/.stl file')
    parser.add_argument('text', help='affordance text, e.g. "pour" or "hold it by the handle"')
    parser.add_argument('--out', type=Path, default=None,
                        help='PNG path (default out/affordance_<source>_<text>.png)')
    parser.add_argument('--checkpoint', type=Path, default=None, help='default: the shipped checkpoint')
    parser.add_argument('--threshold', type=float, default=0.5)
    parser.add_argument('--points', type=int, default=4000, help='surface samples for meshes')
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--text-mode', choices=('nearest', 'open'), default='nearest',
                        help="'open' scores the text's own embedding (OpenAD); 'nearest' its closest label")
    args = parser.parse_args(argv)
    try:
        points = load_cloud(args.source, args.points)
        segmenter = AffordanceSegmenter(args.checkpoint, device=args.device)
        result = segmenter.segment(points, args.text, args.threshold, args.text_mode)
    except (SegmentationError, FileNotFoundError, KeyError) as error:
        print(f'segment_affordance: {error}', file=sys.stderr)
        return 2
    from .plotting import save_heatmap
    slug = ''.join(c if c.isalnum() else '_' for c in f'{Path(args.source).stem}_{args.text}')
    out = args.out or Path('out') / f'affordance_{slug}.png'
    nearest = ', '.join(f'{label} {similarity:.2f}'
                        for label, similarity in zip(result.match.labels, result.match.similarities))
    save_heatmap(points, result.scores, out,
                 f'{args.source}: "{args.text}"  (nearest trained: {nearest}); '
                 f'{int(result.region.sum())}/{len(points)} points >= {args.threshold}')
    print(f'{int(result.region.sum())} of {len(points)} points score >= {args.threshold} for {args.text!r}; '
          f'nearest trained affordances: {nearest}')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
