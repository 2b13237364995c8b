r"""``sample_grasps``: sample grasps for a named object or a point-cloud file; write a GraspSet and a gallery.

Examples::

    sample_grasps --object contactdb+apple --hand allegro --num-grasps 16 --out out/sampler/apple_allegro.npz
    sample_grasps --cloud scan.npy --hand barrett --sampler ddpm   # .npy (N, 3), .ply/.pcd/.xyz via Open3D

The ``.npz`` is the physics validator's GraspSet format; the PNG gallery goes beside it (``--gallery``).
"""
import argparse
from pathlib import Path
import sys

import numpy as np

from .guidance import add_guidance_arguments, DEFAULT_GUIDANCE, guidance_from_arguments, GuidanceConfigError
from .policy import SAMPLER_KINDS


def read_cloud(path: Path) -> np.ndarray:
    """Read (N, 3) points from .npy, .npz (key 'points'), .txt/.xyz, or any Open3D point-cloud file."""
    suffix = path.suffix.lower()
    if suffix == '.npy':
        return np.load(path).reshape(-1, 3)
    if suffix == '.npz':
        with np.load(path) as data:
            return np.asarray(data['points']).reshape(-1, 3)
    if suffix in ('.txt', '.xyz', '.csv'):
        return np.loadtxt(path, delimiter=',' if suffix == '.csv' else None)[:, :3]
    import open3d as o3d
    return np.asarray(o3d.io.read_point_cloud(str(path)).points)


def render_gallery(grasps, points: np.ndarray, path: Path, max_panels: int = 8) -> Path:
    """Draw up to ``max_panels`` grasps with the object cloud into one PNG."""
    import torch
    from dexgrasp_hands import render
    from .hand_cloud import hand_model
    model = hand_model(grasps.hand)
    n = min(max_panels, len(grasps))
    figure, axes = render.new_figure(n)
    axes = np.atleast_1d(axes).ravel()
    rotation = torch.as_tensor(grasps.rotation[:n], dtype=torch.float32)
    translation = torch.as_tensor(grasps.translation[:n], dtype=torch.float32)
    theta = torch.as_tensor(grasps.theta[:n], dtype=torch.float32)
    config = model.config_from_pose(rotation, translation, theta)
    for i in range(n):
        render.draw_hand(axes[i], model, config[i:i + 1], object_points=points,
                         title=f'{model.spec.display_name} #{i}', show_points=False)
    render.save_figure(figure, path)
    return path


def build_parser() -> argparse.ArgumentParser:
    """Return the command's argument parser."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--object', help='a MultiDex object name, e.g. contactdb+apple')
    source.add_argument('--cloud', type=Path, help='a point-cloud file (.npy, .npz, .xyz, .ply, .pcd)')
    parser.add_argument('--hand', default='allegro')
    parser.add_argument('--num-grasps', type=int, default=16)
    parser.add_argument('--sampler', default='ddim', choices=SAMPLER_KINDS)
    parser.add_argument('--steps', type=int, default=10, help='DDIM steps')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--checkpoint', type=Path, default=None, help='default: the shipped checkpoint')
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--out', type=Path, default=Path('out/sampler/grasps.npz'))
    parser.add_argument('--gallery', action=argparse.BooleanOptionalAction, default=True,
                        help='write <out>.png (default on)')
    add_guidance_arguments(parser, DEFAULT_GUIDANCE)
    return parser


def main(argv=None) -> int:
    """Sample and write the grasps."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        guidance = guidance_from_arguments(args, DEFAULT_GUIDANCE)
    except GuidanceConfigError as error:
        parser.error(str(error))
    import torch
    torch.set_num_threads(max(1, torch.get_num_threads()))
    from .sampler import GraspSampler, SampleRequestError
    if args.object:
        from dexgrasp_hands.objects import load_object, sample_object_cloud, UnknownObject
        try:
            points = sample_object_cloud(load_object(args.object).mesh, 2048, args.seed).points
        except UnknownObject as error:
            print(error, file=sys.stderr)
            return 2
    else:
        if not args.cloud.exists():
            print(f'{args.cloud}: no such file', file=sys.stderr)
            return 2
        points = read_cloud(args.cloud)
    sampler = GraspSampler(args.checkpoint, args.device)
    try:
        result = sampler.sample(points, args.hand, args.num_grasps, args.sampler, args.steps, args.seed,
                                object_name=args.object or '', frame_id='object', guidance=guidance)
    except SampleRequestError as error:
        print(error, file=sys.stderr)
        return 2
    result.grasps.extras['pregrasp_theta'] = result.pregrasp_theta
    path = result.grasps.save(args.out)
    print(f'{len(result.grasps)} {result.grasps.hand} grasps in {result.elapsed_s:.2f} s -> {path}',
          file=sys.stderr)
    if args.gallery:
        png = render_gallery(result.grasps, points, args.out.with_suffix('.png'))
        print(f'gallery -> {png}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
