#!/usr/bin/env python3
"""Why ``poisson`` falls back to the convex hull on full clouds, and what a closed surface costs.

Issue 26's reconstruction goal is <= 1 s per cloud. For each object this samples the 2048-point full cloud the
benchmarks use, runs the screened Poisson step at each ``--depths`` (normals as ``reconstruction``), drops
the connected pieces under 5 % of the surface area, fills holes, and reports: whether the surface is closed
then, its open edges, its Chamfer distance to the true mesh, the Poisson time, and the CoACD time on it
decimated to ``--faces`` triangles (the decomposition ``poisson`` needs). Nothing is written.

    source scripts/env.sh && python3 scripts/poisson_closure_trial.py --objects contactdb+mug ycb+pear
"""
import argparse
import time

import numpy as np
import open3d as o3d
import trimesh

from dexgrasp_hands.objects import load_object, sample_object_cloud
from dexgrasp_physics.collision import convex_pieces
from dexgrasp_physics.reconstruction import _as_trimesh, _oriented_cloud, chamfer_mm, check_cloud

SMALL_PIECE_AREA = 0.05


def closed_candidate(mesh: trimesh.Trimesh) -> tuple:
    """Return (mesh without small pieces, holes filled; open edges before filling)."""
    pieces = mesh.split(only_watertight=False)
    total = sum(piece.area for piece in pieces)
    kept = trimesh.util.concatenate([piece for piece in pieces if piece.area > SMALL_PIECE_AREA * total])
    open_edges = len(trimesh.grouping.group_rows(kept.edges_sorted, require_count=1))
    trimesh.repair.fill_holes(kept)
    return kept, open_edges


def decimated(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """Return the mesh simplified to at most ``faces`` triangles (quadric decimation)."""
    if len(mesh.faces) <= faces:
        return mesh
    o3d_mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                         o3d.utility.Vector3iVector(mesh.faces))
    simple = o3d_mesh.simplify_quadric_decimation(faces)
    return trimesh.Trimesh(np.asarray(simple.vertices), np.asarray(simple.triangles))


def main() -> None:
    """Print one line per (object, depth)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--objects', nargs='+',
                        default=['contactdb+water_bottle', 'contactdb+mug', 'ycb+pear',
                                 'contactdb+rubber_duck', 'contactdb+camera', 'contactdb+cup'])
    parser.add_argument('--depths', nargs='+', type=int, default=[6, 7, 8])
    parser.add_argument('--faces', type=int, default=2000)
    args = parser.parse_args()
    for name in args.objects:
        truth = load_object(name).mesh
        points = check_cloud(sample_object_cloud(truth, 2048, 0).points)
        for depth in args.depths:
            started = time.perf_counter()
            cloud = _oriented_cloud(points)
            surface, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(cloud, depth=depth,
                                                                                   n_threads=1)
            mesh, open_edges = closed_candidate(_as_trimesh(surface))
            poisson_s = time.perf_counter() - started
            closed = bool(mesh.is_watertight and mesh.is_winding_consistent)
            line = (f'{name:24s} depth {depth}: {poisson_s:.2f} s, open edges {open_edges:4d}, '
                    f'closed {closed}, Chamfer {chamfer_mm(mesh, truth):.2f} mm')
            if closed:
                started = time.perf_counter()
                pieces = convex_pieces(decimated(mesh, args.faces), use_cache=False)
                line += f', CoACD on {args.faces} faces {time.perf_counter() - started:.2f} s ' \
                        f'({len(pieces.vertices)} pieces)'
            print(line, flush=True)


if __name__ == '__main__':
    main()
