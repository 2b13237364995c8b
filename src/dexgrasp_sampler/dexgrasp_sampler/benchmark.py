r"""``benchmark_sampler``: wall time and peak memory to sample 64 grasps per hand, DDPM T=100/1000 and DDIM.

Example::

    OMP_NUM_THREADS=2 benchmark_sampler --threads 2 --out out/sampler/benchmark.csv

The T=1000 row runs the same network with a T=1000 schedule (speed does not depend on the weights; a
checkpoint trained with T=1000 samples at the same cost). Peak memory: the peak resident set size of
the process (``resource.getrusage`` max RSS, MiB) after each run, and its growth during that run.
"""
import argparse
from dataclasses import replace
from pathlib import Path
import resource
import sys
import time

import torch


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def build_parser() -> argparse.ArgumentParser:
    """Return the command's argument parser."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=None, help='default: the shipped checkpoint')
    parser.add_argument('--hands', nargs='*', default=None, help='default: the hands of the checkpoint')
    parser.add_argument('--num-grasps', type=int, default=64)
    parser.add_argument('--ddim-steps', type=int, default=10)
    parser.add_argument('--runs', nargs='*', default=['ddim', 'ddpm100', 'ddpm1000'],
                        help='any of ddim, ddpm100, ddpm1000')
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--object', default='contactdb+apple')
    parser.add_argument('--out', type=Path, default=Path('out/sampler/benchmark.csv'))
    return parser


def main(argv=None) -> int:
    """Time every (hand, sampler) pair once after a warm-up; print and write a CSV."""
    args = build_parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    from dexgrasp_hands.objects import load_object, sample_object_cloud
    from .hand_cloud import hand_model
    from .sampler import GraspSampler
    from .scheduler import NoiseScheduler
    sampler = GraspSampler(args.checkpoint)
    hands = args.hands or sampler.hands
    points = sample_object_cloud(load_object(args.object).mesh, 2048, 0).points
    for hand in hands:                                       # load models and subsets outside the timing
        hand_model(hand)
        sampler.sample(points, hand, 4, 'ddim', 2, seed=0)
    policy = sampler.policy
    original = policy.scheduler
    rows = ['hand,sampler,T,network_evaluations,num_grasps,wall_s,grasps_per_s,peak_rss_mib,rss_growth_mib']
    print(f'{"hand":16s} {"sampler":10s} {"T":>5s} {"evals":>5s} {"wall s":>8s} {"grasps/s":>9s} '
          f'{"peak RSS MiB":>12s}')
    for run in args.runs:
        kind, T = ('ddim', original.n_steps) if run == 'ddim' else ('ddpm', int(run[4:]))
        policy.scheduler = (NoiseScheduler(replace(policy.config.diffusion, n_steps=T))
                            if T != original.n_steps else original)
        evals = len(policy.scheduler.ddim_timesteps(args.ddim_steps)) if kind == 'ddim' else T
        for hand in hands:
            before = _rss_mib()
            started = time.perf_counter()
            sampler.sample(points, hand, args.num_grasps, kind, args.ddim_steps, seed=0)
            wall = time.perf_counter() - started
            peak = _rss_mib()
            label = f'ddim{args.ddim_steps}' if kind == 'ddim' else 'ddpm'
            rate = args.num_grasps / wall
            rows.append(f'{hand},{label},{T},{evals},{args.num_grasps},{wall:.3f},{rate:.1f},'
                        f'{peak:.0f},{peak - before:.0f}')
            print(f'{hand:16s} {label:10s} {T:5d} {evals:5d} {wall:8.3f} {rate:9.1f} {peak:12.0f}',
                  flush=True)
    policy.scheduler = original
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text('\n'.join(rows) + '\n')
    print(f'threads {args.threads}; checkpoint {sampler.checkpoint}; wrote {args.out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
