r"""``benchmark_sampler``: wall time and peak memory to sample 64 grasps per hand, DDPM T=100/1000 and DDIM.

Example::

    OMP_NUM_THREADS=2 benchmark_sampler --threads 2 --out out/sampler/benchmark.csv

Each row is one ``GraspSampler.sample`` call (cloud FPS, sampling, pregrasp), the best of ``--repeats``
after a warm-up. A DDPM run whose T differs from the checkpoint's (the shipped one has T=100, so the
T=1000 row) cannot use the trained weights: it runs an UNTRAINED network of the checkpoint's architecture
with a T-step schedule, marked ``timing-only`` (its cost per step is that of the trained network; its
grasps mean nothing). Peak memory: the process's peak resident set size during the call (Linux ``VmHWM``,
reset before each call through ``/proc/self/clear_refs``; where that is refused, the lifetime peak), and
its growth over the resident size before the call.
"""
import argparse
import copy
from dataclasses import replace
from pathlib import Path
import re
import resource
import statistics
import sys
import time

import torch

TARGET_GRASPS_PER_S = 50.0          # issue 5: the few-step sampler, 64 grasps, 2 CPU threads


def _status_mib(field: str) -> float | None:
    try:
        match = re.search(rf'{field}:\s+(\d+) kB', Path('/proc/self/status').read_text())
    except OSError:
        return None
    return int(match.group(1)) / 1024.0 if match else None


def _reset_peak() -> bool:
    """Reset the kernel's peak-RSS counter of this process; False where that is not possible."""
    try:
        Path('/proc/self/clear_refs').write_text('5')
        return True
    except OSError:
        return False


def _peak_mib(reset_worked: bool) -> float:
    peak = _status_mib('VmHWM') if reset_worked else None
    return peak if peak is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def build_parser() -> argparse.ArgumentParser:
    """Return the command's argument parser."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=None, help='default: the shipped checkpoint')
    parser.add_argument('--hands', nargs='*', default=None, help='default: the hands of the checkpoint')
    parser.add_argument('--num-grasps', type=int, default=64)
    parser.add_argument('--ddim-steps', type=int, default=10, help='steps of the few-step (DDIM) sampler')
    parser.add_argument('--runs', nargs='*', default=['ddim', 'ddpm100', 'ddpm1000'],
                        help='any of ddim, ddpm<T> (e.g. ddpm100, ddpm1000)')
    parser.add_argument('--repeats', type=int, default=3, help='timed calls per DDIM row (best is shown)')
    parser.add_argument('--ddpm-repeats', type=int, default=1, help='timed calls per DDPM row')
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--object', default='contactdb+apple')
    parser.add_argument('--guidance', nargs='*', default=['none'],
                        help='collision guidance modes to time with the DDIM run (guidance.GUIDANCE_MODES, '
                             'their default settings), e.g. none guided+refine')
    parser.add_argument('--out', type=Path, default=Path('out/sampler/benchmark.csv'))
    return parser


def timing_only_sampler(sampler, n_steps: int):
    """Return a copy of ``sampler`` whose network is untrained, same architecture, T = ``n_steps``."""
    from .policy import MultiHandDiffuser
    config = replace(sampler.config, diffusion=replace(sampler.config.diffusion, n_steps=n_steps))
    clone = copy.copy(sampler)
    clone.policy = MultiHandDiffuser(config, copy.deepcopy(sampler.policy.normalizer)).eval()
    clone.config = config
    return clone


def _parse_run(run: str, checkpoint_steps: int):
    """Return (sampler kind, T) of a ``--runs`` entry."""
    if run == 'ddim':
        return 'ddim', checkpoint_steps
    if run.startswith('ddpm') and run[4:].isdigit():
        return 'ddpm', int(run[4:])
    raise SystemExit(f'unknown run {run!r}: expected ddim or ddpm<T>')


def _time_call(sampler, points, hand: str, args, kind: str, repeats: int, guidance) -> dict:
    """Best and median wall time and the peak memory of ``repeats`` sampling calls."""
    walls, peaks, growths = [], [], []
    for _ in range(max(1, repeats)):
        reset = _reset_peak()
        before = _status_mib('VmRSS') or 0.0
        started = time.perf_counter()
        sampler.sample(points, hand, args.num_grasps, kind, args.ddim_steps, seed=0, guidance=guidance)
        walls.append(time.perf_counter() - started)
        peaks.append(_peak_mib(reset))
        growths.append(peaks[-1] - before)
    return {'wall': min(walls), 'median': statistics.median(walls), 'peak': max(peaks),
            'growth': max(growths)}


def main(argv=None) -> int:
    """Time every (hand, sampler) pair after a warm-up; print a table and write a CSV."""
    args = build_parser().parse_args(argv)
    from .guidance import GuidanceConfig, GUIDANCE_MODES
    unknown = [mode for mode in args.guidance if mode not in GUIDANCE_MODES]
    if unknown:
        raise SystemExit(f'unknown guidance {unknown}: expected some of {list(GUIDANCE_MODES)}')
    torch.set_num_threads(args.threads)
    from dexgrasp_hands.objects import load_object, sample_object_cloud
    from .hand_cloud import hand_model
    from .sampler import GraspSampler
    sampler = GraspSampler(args.checkpoint)
    hands = args.hands or sampler.hands
    points = sample_object_cloud(load_object(args.object).mesh, 2048, 0).points
    for hand in hands:                                       # load models and subsets outside the timing
        hand_model(hand)
        sampler.sample(points, hand, 4, 'ddim', 2, seed=0)
    trained_steps = sampler.config.diffusion.n_steps
    rows = ['hand,sampler,T,weights,network_evaluations,num_grasps,wall_s,median_wall_s,grasps_per_s,'
            'peak_rss_mib,rss_growth_mib']
    print(f'{"hand":16s} {"sampler":20s} {"T":>5s} {"evals":>5s} {"wall s":>8s} {"grasps/s":>9s} '
          f'{"peak RSS MiB":>12s} {"growth MiB":>10s}  weights')
    misses = []
    for run in args.runs:
        kind, T = _parse_run(run, trained_steps)
        runner = sampler if T == trained_steps else timing_only_sampler(sampler, T)
        weights = 'checkpoint' if runner is sampler else 'timing-only (untrained)'
        evals = len(runner.policy.scheduler.ddim_timesteps(args.ddim_steps)) if kind == 'ddim' else T
        base_label = f'ddim{args.ddim_steps}' if kind == 'ddim' else 'ddpm'
        modes = args.guidance if kind == 'ddim' else ['none']
        for mode, hand in [(mode, hand) for mode in modes for hand in hands]:
            guidance = GuidanceConfig(mode=mode)
            label = f'{base_label}+{mode}' if guidance.active else base_label
            if guidance.active:
                runner.sample(points, hand, 4, 'ddim', 2, seed=0, guidance=guidance)     # warm-up
            result = _time_call(runner, points, hand, args, kind, args.repeats if kind == 'ddim' else
                                args.ddpm_repeats, guidance)
            rate = args.num_grasps / result['wall']
            if kind == 'ddim' and rate < TARGET_GRASPS_PER_S:
                misses.append(hand)
            rows.append(f'{hand},{label},{T},{weights},{evals},{args.num_grasps},{result["wall"]:.3f},'
                        f'{result["median"]:.3f},{rate:.1f},{result["peak"]:.0f},{result["growth"]:.0f}')
            print(f'{hand:16s} {label:20s} {T:5d} {evals:5d} {result["wall"]:8.3f} {rate:9.1f} '
                  f'{result["peak"]:12.0f} {result["growth"]:10.0f}  {weights}', flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text('\n'.join(rows) + '\n')
    if 'ddim' in args.runs:
        verdict = f'below target: {misses}' if misses else 'all hands at or above target'
        print(f'few-step target {TARGET_GRASPS_PER_S:.0f} grasps/s: {verdict}')
    print(f'threads {args.threads}; checkpoint {sampler.checkpoint}; wrote {args.out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
