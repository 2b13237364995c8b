r"""``train_sampler``: train MultiHandDiffuser (one ablation config), with checkpoints, resume, logs, EMA.

Examples::

    train_sampler --ablation fullset --data-root src/dexgrasp_dataset/data --out out/sampler/fullset
    torchrun --nproc_per_node 2 -m dexgrasp_sampler.workspace --ablation fullset ...   # DDP (gloo on CPU)

The output folder holds ``latest.pt`` (state_dict, EMA, optimizer, config, data record; ``--resume``
continues from it), ``ckpt_<iteration>.pt`` every ``--checkpoint-every``, ``train_log.csv``,
``loss_curve.png`` and ``final_ema.pt`` (EMA weights + config + data record: what gets shipped).

``--init-from CHECKPOINT`` starts from a trained model instead of random weights (for example the shipped
one, on a dataset that has grown since): its EMA weights and normalizer, a fresh optimizer, and the weight
average's warm-up counted from the checkpoint's iterations. The checkpoint must have the run's ablation,
network and schedule.
"""
import argparse
import copy
import csv
from dataclasses import replace
import os
from pathlib import Path
import sys
import time
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.distributed as dist

from .config import ABLATIONS, ablation_config, DiffusionConfig, ModelConfig, SamplerConfig, TrainConfig
from .hand_cloud import hand_model
from .model.normalizer import PoseNormalizer
from .policy import MultiHandDiffuser

if TYPE_CHECKING:   # the training data (and the Open3D it needs) is imported by train(), not by the node
    from .dataset import TrainingData

CHECKPOINT_FORMAT = 'dexgrasp_sampler_checkpoint'
CHECKPOINT_VERSION = 1


def fitted_normalizer(data: 'TrainingData') -> PoseNormalizer:
    """Return a normalizer with the joint limits of the hands in ``data`` and its translation box."""
    from dexgrasp_hands.hand_specs import HAND_NAMES
    normalizer = PoseNormalizer()
    for class_id in np.unique(data.hand_class):
        model = hand_model(HAND_NAMES[int(class_id)])
        normalizer.set_hand(model.class_id, model.lower, model.upper, model.mask)
    normalizer.fit_translation(torch.as_tensor(data.h[:, :3]))
    return normalizer


def save_checkpoint(path, policy, config: SamplerConfig, data_info: dict, ema=None, optimizer=None,
                    iteration: int = 0, extra: dict | None = None) -> Path:
    """Write a checkpoint (atomically): state_dict(s) + config + data record."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {'format': CHECKPOINT_FORMAT, 'version': CHECKPOINT_VERSION, 'config': config.to_dict(),
             'data': data_info, 'iteration': iteration, 'model': policy.state_dict()}
    if ema is not None:
        state['ema'] = ema.state_dict()
    if optimizer is not None:
        state['optimizer'] = optimizer.state_dict()
    state.update(extra or {})
    temporary = path.with_suffix('.tmp')
    torch.save(state, temporary)
    os.replace(temporary, path)
    return path


def read_checkpoint(path, device='cpu') -> dict:
    """Return a checkpoint's dict; ValueError if the file is not one of ours."""
    state = torch.load(path, map_location=device, weights_only=False)
    if state.get('format') != CHECKPOINT_FORMAT or state.get('version') != CHECKPOINT_VERSION:
        raise ValueError(f'{path}: not a {CHECKPOINT_FORMAT} version {CHECKPOINT_VERSION} file')
    return state


def load_policy(path, device='cpu', use_ema: bool = True):
    """Return (policy in eval mode, checkpoint dict) from a checkpoint; EMA weights when present."""
    state = read_checkpoint(path, device)
    policy = MultiHandDiffuser(SamplerConfig.from_dict(state['config'])).to(device)
    policy.load_state_dict(state['ema'] if use_ema and 'ema' in state else state['model'])
    return policy.eval(), state


def ema_decay(iteration: int, max_decay: float) -> float:
    """Decay of the weight average after ``iteration`` steps: (1 + i) / (10 + i), capped at ``max_decay``.

    A fixed 0.999 from the start leaves 39 % of the early weights in the average after 1000 iterations (the
    Table 1 runs at that budget sampled off the object); with this warm-up (TensorFlow's ``num_updates``
    rule) the average always spans roughly the last tenth of training.
    """
    return min(max_decay, (1.0 + iteration) / (10.0 + iteration))


def _ema_update(ema, model, decay: float) -> None:
    with torch.no_grad():
        for ema_p, p in zip(ema.parameters(), model.parameters()):
            ema_p.mul_(decay).add_(p.detach(), alpha=1 - decay)


def _plot_loss(csv_path: Path, png_path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows = list(csv.DictReader(csv_path.open()))
    if not rows:
        return
    figure, ax = plt.subplots(figsize=(6, 4))
    ax.plot([int(r['iteration']) for r in rows], [float(r['loss']) for r in rows], label='loss (window mean)')
    ax.set_xlabel('iteration')
    ax.set_ylabel('masked L1 noise loss')
    ax.set_yscale('log')
    ax.grid(alpha=0.3)
    ax.legend()
    figure.tight_layout()
    figure.savefig(png_path, dpi=100)
    plt.close(figure)


def read_warm_start(config: SamplerConfig, device='cpu') -> dict | None:
    """Return the checkpoint that ``config.train.init_from`` names, or None; ValueError if it can't serve.

    A warm start needs the same network and noise schedule: the weights would not load, or would denoise
    another schedule's noise levels.
    """
    path = config.train.init_from
    if not path:
        return None
    if not Path(path).is_file():
        raise ValueError(f'--init-from {path}: no such checkpoint')
    state = read_checkpoint(path, device)
    theirs = SamplerConfig.from_dict(state['config'])
    if config.model.use_hold_mask and not theirs.model.use_hold_mask:   # gains the channel: widened_weights
        theirs = replace(theirs, model=replace(theirs.model, use_hold_mask=True))
    differing = [name for name in ('ablation', 'model', 'diffusion')
                 if getattr(theirs, name) != getattr(config, name)]
    if differing:
        raise ValueError(f'--init-from {path}: its {", ".join(differing)} config differs from this run\'s')
    return state


def widened_weights(weights: dict, policy) -> dict:
    """Return a warm start's weights shaped for ``policy``: what it lacks (a hold mask's parts) is new.

    A layer whose input grew by new feature columns keeps its old columns; the new ones are drawn at the
    old ones' scale (seeded). An all-zero input (no hold region) then gives exactly the old model, and a
    region moves the features from the first step, so training learns to use it (zero columns learned
    too slowly to matter in 1500 iterations). Layers the warm start has not (the region embedding) keep
    ``policy``'s initialization, whose zero output also leaves the old model as it was.
    """
    ours = policy.state_dict()
    out = {key: value for key, value in ours.items() if key not in weights}
    out.update(weights)
    generator = torch.Generator().manual_seed(0)
    for key, value in weights.items():
        target = ours.get(key)
        if target is not None and value.dim() == 2 and target.shape[0] == value.shape[0] \
                and target.shape[1] > value.shape[1]:
            shape = (value.shape[0], target.shape[1] - value.shape[1])
            new = torch.randn(shape, generator=generator, dtype=value.dtype) * float(value.std())
            out[key] = torch.cat([value, new.to(value.device)], dim=1)
    return out


def parameter_groups(network, tc: TrainConfig) -> list:
    """Adam's parameter groups: the hold region's embedding at ``tc.hold_lr``, the rest at ``tc.lr``.

    Warm-started at the base rate, the region embedding's weights grew to about a thirtieth of the others' in
    1000 iterations and the samples did not follow the region yet.
    """
    named = list(network.named_parameters())
    region = [p for name, p in named if name.startswith('region_mlp.')]
    rest = [p for name, p in named if not name.startswith('region_mlp.')]
    return [{'params': rest}] + ([{'params': region, 'lr': tc.hold_lr}] if region else [])


def _warm_start_record(path, state: dict) -> dict:
    data = state.get('data', {})
    return {'path': str(path), 'iteration': int(state.get('iteration', 0)),
            'n_grasps': data.get('n_grasps'), 'index_sha256': data.get('index_sha256')}


def train(config: SamplerConfig, out_dir, device='cpu', resume: bool = False,
          data: 'TrainingData | None' = None, progress: bool = True) -> dict:
    """Run training; returns {'losses': [...], 'final': path}. Under torchrun every rank runs this."""
    distributed = int(os.environ.get('WORLD_SIZE', '1')) > 1
    if distributed and not dist.is_initialized():
        dist.init_process_group('nccl' if str(device).startswith('cuda') else 'gloo')
    rank = dist.get_rank() if distributed else 0
    world = dist.get_world_size() if distributed else 1
    if str(device).startswith('cuda') and distributed:
        device = f'cuda:{int(os.environ.get("LOCAL_RANK", 0))}'
    out_dir = Path(out_dir)
    tc = config.train
    torch.manual_seed(tc.seed)
    if data is None:
        from .dataset import load_training_data
        data = load_training_data(tc, config.model.object_points)
    if config.model.use_hold_mask and data.hand_distance is None:
        data = data.with_hand_distances()
    policy = MultiHandDiffuser(config, fitted_normalizer(data)).to(device)
    ema = copy.deepcopy(policy).requires_grad_(False)
    optimizer = torch.optim.Adam(parameter_groups(policy.network, tc), lr=tc.lr)
    start = 0
    latest = out_dir / 'latest.pt'
    resuming = resume and latest.exists()
    warm = read_warm_start(config, device)
    extra = {'hardware': _hardware(device), 'world_size': world}
    warm_iterations = 0
    if warm is not None:
        warm_iterations = int(warm.get('iteration', 0))
        extra['init_from'] = _warm_start_record(tc.init_from, warm)
    if warm is not None and not resuming:      # a resumed run has its own weights in latest.pt
        # the EMA weights become both the trained and the averaged model; the normalizer comes with them
        weights = widened_weights(warm['ema'] if 'ema' in warm else warm['model'], policy)
        policy.load_state_dict(weights)
        ema.load_state_dict(weights)
    if resuming:
        state = read_checkpoint(latest, device)
        policy.load_state_dict(state['model'])
        ema.load_state_dict(state['ema'])
        optimizer.load_state_dict(state['optimizer'])
        start = int(state['iteration'])
    model = torch.nn.parallel.DistributedDataParallel(policy) if distributed else policy
    rng = np.random.default_rng([tc.seed, rank, start])
    generator = torch.Generator().manual_seed(tc.seed * 1000 + rank * 7919 + start)
    csv_path = out_dir / 'train_log.csv'
    if rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
        if not (resume and csv_path.exists()):
            csv_path.write_text('iteration,loss,lr,seconds,world_size\n')
    per_rank = max(1, tc.batch_size // world)
    losses, window = [], []
    started = time.perf_counter()
    bar = None
    if progress and rank == 0:
        from tqdm import tqdm
        bar = tqdm(total=tc.n_iterations, initial=start, unit='it', desc=f'train {config.ablation}')
    neighbours = policy.network.object_encoder.neighbours(
        torch.as_tensor(data.object_clouds, dtype=torch.float32, device=device))   # once, not per batch
    for iteration in range(start + 1, tc.n_iterations + 1):
        index = rng.integers(0, len(data), per_rank)
        policy.loss_generator = generator
        batch = data.batch(index, device, neighbours)
        if config.model.use_hold_mask:
            batch['object_hold'] = torch.as_tensor(
                data.hold_masks(index, rng, tc.hold_mask_share, tc.hold_radius_m)).to(device)
        loss = model(batch)   # through the DDP wrapper: gradients all-reduced
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        _ema_update(ema.network, policy.network, ema_decay(warm_iterations + iteration, tc.ema_decay))
        value = float(loss.detach())
        losses.append(value)
        window.append(value)
        if bar is not None:
            bar.update()
            bar.set_postfix(loss=f'{value:.4f}')
        if rank == 0 and (iteration % tc.log_every == 0 or iteration == tc.n_iterations):
            with csv_path.open('a') as f:
                seconds = time.perf_counter() - started
                f.write(f'{iteration},{np.mean(window):.6f},{tc.lr},{seconds:.1f},{world}\n')
            window = []
        if rank == 0 and (iteration % tc.checkpoint_every == 0 or iteration == tc.n_iterations):
            save_checkpoint(latest, policy, config, data.info, ema, optimizer, iteration, extra)
            if iteration % tc.checkpoint_every == 0:
                save_checkpoint(out_dir / f'ckpt_{iteration:06d}.pt', policy, config, data.info, ema,
                                optimizer, iteration, extra)
            _plot_loss(csv_path, out_dir / 'loss_curve.png')
    if bar is not None:
        bar.close()
    final = out_dir / 'final_ema.pt'
    if rank == 0:
        # shipped form: EMA weights as the model, no optimizer
        save_checkpoint(final, ema, config, data.info, iteration=tc.n_iterations,
                        extra=dict(extra, train_seconds=time.perf_counter() - started))
        _plot_loss(csv_path, out_dir / 'loss_curve.png')
    if distributed:
        dist.barrier()
    return {'losses': losses, 'final': final, 'rank': rank, 'world_size': world, 'policy': policy}


def _hardware(device) -> str:
    if str(device).startswith('cuda') and torch.cuda.is_available():
        return torch.cuda.get_device_name(0)
    import platform
    return f'cpu ({platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads)'


def build_parser() -> argparse.ArgumentParser:
    """Return the command's argument parser."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--ablation', default='fullset', choices=ABLATIONS)
    parser.add_argument('--data-root', default=TrainConfig.data_root)
    parser.add_argument('--extra-data-roots', nargs='*', default=[],
                        help='further dataset roots (e.g. harvest_grasps output) trained on with --data-root')
    parser.add_argument('--hands', nargs='*', default=[], help='hands to train on (default: all in the data)')
    parser.add_argument('--objects', nargs='*', default=[],
                        help="objects or sets: 'train' (MultiDex), 'wide-train' (issue 30's wider set), "
                             "'generated' (make_grasp_objects); "
                             'default: the MultiDex training split; evaluation objects are refused')
    parser.add_argument('--single-view-copies', type=int, default=TrainConfig.single_view_copies,
                        help='also show every grasp with this many depth-camera views of its object '
                             '(issue 26: one checkpoint for full clouds and single views); '
                             '0: full clouds only')
    parser.add_argument('--include-unvalidated', action='store_true', help='development only')
    parser.add_argument('--raw-unfiltered', action='store_true', help='development only: every grasp')
    parser.add_argument('--iterations', type=int, default=TrainConfig.n_iterations)
    parser.add_argument('--batch-size', type=int, default=TrainConfig.batch_size)
    parser.add_argument('--lr', type=float, default=TrainConfig.lr)
    parser.add_argument('--ema-decay', type=float, default=TrainConfig.ema_decay)
    parser.add_argument('--seed', type=int, default=TrainConfig.seed)
    parser.add_argument('--checkpoint-every', type=int, default=TrainConfig.checkpoint_every)
    parser.add_argument('--diffusion-steps', type=int, default=DiffusionConfig.n_steps,
                        help='T (100/500/1000)')
    parser.add_argument('--schedule', default=DiffusionConfig.schedule, choices=('cosine', 'linear'))
    parser.add_argument('--width', type=int, default=ModelConfig.width)
    parser.add_argument('--layers', type=int, default=ModelConfig.n_layers)
    parser.add_argument('--hold-mask', action='store_true',
                        help='a hold-mask model (hold sampling): the object points carry a hold region')
    parser.add_argument('--hold-mask-share', type=float, default=TrainConfig.hold_mask_share,
                        help='share of a batch that sees a hold region (the rest: an empty one)')
    parser.add_argument('--device', default='cpu', help="'cpu' (default) or 'cuda'")
    parser.add_argument('--threads', type=int, default=1, help='torch threads per process on the CPU')
    parser.add_argument('--out', type=Path, default=Path('out/sampler/train'))
    parser.add_argument('--resume', action='store_true', help='continue from <out>/latest.pt')
    parser.add_argument('--init-from', type=Path, default=None,
                        help='start from this checkpoint\'s weights (same ablation, network and schedule)')
    return parser


def config_from_args(args) -> SamplerConfig:
    """Return the SamplerConfig the command line describes."""
    if args.single_view_copies < 0:
        raise ValueError(f'--single-view-copies {args.single_view_copies}: expected 0 or more')
    train_config = TrainConfig(data_root=args.data_root, extra_data_roots=tuple(args.extra_data_roots),
                               single_view_copies=args.single_view_copies,
                               hands=tuple(args.hands), objects=tuple(args.objects),
                               include_unvalidated=args.include_unvalidated,
                               raw_unfiltered=args.raw_unfiltered, lr=args.lr, batch_size=args.batch_size,
                               n_iterations=args.iterations, ema_decay=args.ema_decay, seed=args.seed,
                               checkpoint_every=args.checkpoint_every,
                               init_from=str(args.init_from) if args.init_from else '',
                               hold_mask_share=args.hold_mask_share)
    model = replace(ModelConfig(), width=args.width, n_layers=args.layers)
    diffusion = DiffusionConfig(n_steps=args.diffusion_steps, schedule=args.schedule)
    config = ablation_config(args.ablation, model, diffusion, train_config)
    if args.hold_mask:
        config = replace(config, model=replace(config.model, use_hold_mask=True))
    return config


def main(argv=None) -> int:
    """Train from the command line."""
    args = build_parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        config = config_from_args(args)
        read_warm_start(config)
    except ValueError as error:
        print(error, file=sys.stderr)
        return 2
    result = train(config, args.out, args.device, args.resume)
    if result['rank'] == 0:
        print(f"final loss {np.mean(result['losses'][-25:]) if result['losses'] else float('nan'):.4f}; "
              f"wrote {result['final']}", file=sys.stderr)
    if dist.is_initialized():
        dist.destroy_process_group()
    return 0


if __name__ == '__main__':
    sys.exit(main())
