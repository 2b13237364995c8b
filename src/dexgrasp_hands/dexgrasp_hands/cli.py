"""render_hands: draw hands with their labelled point clouds (and optionally an object) into a PNG.

Examples::

    render_hands --out hands.png                                  # all five hands, mid-range posture
    render_hands --hands allegro --posture open --object contactdb+mug --out allegro_mug.png
    render_hands --hands barrett --theta 0,0.5,0.5,0,0.5,0.5,0.5,0.5 --pose 0,0,0,0,1.57,0
"""
import argparse
import sys

import torch

from .hand_model import HandModel
from .hand_specs import HAND_NAMES, hand_spec, UnknownHand
from .objects import load_object, UnknownObject
from . import render

POSTURES = ('mid', 'open', 'closed', 'random')


def _floats(text: str) -> list:
    try:
        return [float(v) for v in text.split(',') if v.strip()]
    except ValueError as error:
        raise argparse.ArgumentTypeError(f'expected comma-separated numbers, got {text!r}') from error


def parse_args(argv=None):
    """Parse the command line."""
    parser = argparse.ArgumentParser(prog='render_hands', description=__doc__.split('\n')[0])
    parser.add_argument('--hands', default='all', help=f'"all" or comma-separated names of {HAND_NAMES}')
    parser.add_argument('--posture', choices=POSTURES, default='mid',
                        help='joint angles when --theta is absent')
    parser.add_argument('--theta', type=_floats, help='joint angles (rad), one hand only')
    parser.add_argument('--pose', type=_floats, default=[0, 0, 0, 0, 0, 0],
                        help='base pose x,y,z (m),roll,pitch,yaw (rad): the six virtual joints')
    parser.add_argument('--object', help='a MultiDex object to draw beside the hand, e.g. contactdb+mug')
    parser.add_argument('--points', type=int, default=1024, help='hand surface points')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--out', default='hands.png', help='PNG path')
    return parser.parse_args(argv)


def posture_theta(model: HandModel, posture: str, seed: int) -> torch.Tensor:
    """Joint angles (1, dof) for a named posture."""
    if posture == 'open':
        return model.pregrasp_theta(model.clamp_theta(torch.zeros(1, model.dof)))
    if posture == 'closed':
        return model.upper.unsqueeze(0).clone()
    if posture == 'random':
        return model.random_theta(1, torch.Generator().manual_seed(seed))
    return ((model.lower + model.upper) / 2).unsqueeze(0)


def build_config(model: HandModel, args) -> torch.Tensor:
    """Return the (1, 6 + dof) configuration asked for on the command line."""
    if len(args.pose) != 6:
        raise ValueError(f'--pose needs 6 numbers (x,y,z,roll,pitch,yaw); got {len(args.pose)}')
    if args.theta is not None:
        if len(args.theta) != model.dof:
            raise ValueError(f'--theta has {len(args.theta)} angles; {model.name} has {model.dof} joints: '
                             f'{", ".join(model.joint_names)}')
        theta = torch.tensor([args.theta])
    else:
        theta = posture_theta(model, args.posture, args.seed)
    return torch.cat([torch.tensor([args.pose]), theta], dim=1)


def main(argv=None) -> int:
    """Render the requested hands into one PNG."""
    args = parse_args(argv)
    try:
        names = HAND_NAMES if args.hands == 'all' else [hand_spec(n).name for n in args.hands.split(',')]
        if args.theta is not None and len(names) != 1:
            raise ValueError('--theta applies to one hand; pass --hands NAME')
        object_model = load_object(args.object) if args.object else None
        figure, axes = render.new_figure(len(names))
        for ax, name in zip(axes, names):
            model = HandModel(name, n_surface_points=args.points, seed=args.seed)
            config = build_config(model, args)
            mesh = None
            if object_model is not None:
                mesh = object_model.mesh.copy()
                # Put the object beside the hand, in front of it along +x, without overlap.
                hand_max_x = max(m.bounds[1, 0] for m, _ in model.posed_meshes(config))
                mesh.apply_translation([hand_max_x - mesh.bounds[0, 0] + 0.02, 0, 0])
            title = (f'{model.spec.display_name} (class {model.class_id}, {model.dof} DoF)\n'
                     f'{render.legend_text(model)}')
            render.draw_hand(ax, model, config, object_mesh=mesh, title=title)
        render.save_figure(figure, args.out)
    except (UnknownHand, UnknownObject, ValueError, FileNotFoundError) as error:
        print(f'render_hands: {error}', file=sys.stderr)
        return 2
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
