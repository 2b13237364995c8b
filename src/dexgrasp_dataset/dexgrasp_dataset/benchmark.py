"""``benchmark_synthesis``: optimizer seconds per annealing step, eager torch against ``torch.compile``.

Per hand (flexion mode; Robotiq-3F also scissor) on one object, one torch thread, the same seed and batch
as the dataset (16 candidates): the one-off compile (first call, from inductor's on-disk cache when it is
warm), then ``--steps`` steps of each backend, alternating, ``--repeats`` times; prints the median
milliseconds per step and the speed-up. The energies the two reach differ (the annealing is chaotic and
the compiled kernels round differently), so it also prints the mean final energy of each.
"""
import argparse
import statistics
import sys
import time

import torch

from dexgrasp_hands.hand_specs import HAND_NAMES

from .config import SynthesisConfig
from .optimizer import compiled_energy_and_grad, optimize_grasps
from .synthesis import cached_hand_model, cached_object_field


def _timed(hand_model, field, config, compiled: bool) -> tuple:
    result = optimize_grasps(hand_model, field, config, seed=1, compiled=compiled)
    return result.seconds, float(result.energy.total.mean())


def benchmark(hand: str, mode: str, object_name: str, steps: int, repeats: int) -> dict:
    """Return compile seconds, median ms per step (eager, compiled) and final energies of one hand."""
    config = SynthesisConfig.for_mode(mode, batch_size=16).with_steps(steps)
    hand_model = cached_hand_model(hand, 1024)
    field = cached_object_field(object_name, config.n_object_points, config.n_object_penetration_points,
                                config.object_sdf_grid)
    started = time.perf_counter()
    optimize_grasps(hand_model, field, config.with_steps(1), seed=0, compiled=True)
    compile_seconds = time.perf_counter() - started
    eager, compiled = [], []
    for _ in range(repeats):
        eager.append(_timed(hand_model, field, config, False))
        compiled.append(_timed(hand_model, field, config, True))
    return {'compile_s': compile_seconds,
            'eager_ms': 1000 * statistics.median(s for s, _ in eager) / steps,
            'compiled_ms': 1000 * statistics.median(s for s, _ in compiled) / steps,
            'eager_energy': eager[0][1], 'compiled_energy': compiled[0][1]}


def main(argv=None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(prog='benchmark_synthesis', description=__doc__.splitlines()[0])
    parser.add_argument('--hands', nargs='+', default=list(HAND_NAMES))
    parser.add_argument('--object', default='ycb+peach')
    parser.add_argument('--steps', type=int, default=100)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    compiled_energy_and_grad()
    print(f'{args.object}, 16 candidates, {args.steps} steps, median of {args.repeats}, one thread '
          f'(torch {torch.__version__})')
    print('| hand | mode | compile (s) | eager ms/step | compiled ms/step | speed-up | final energy eager / '
          'compiled |')
    print('|---|---|---|---|---|---|---|')
    for hand in args.hands:
        for mode in ('flexion', 'scissor') if hand == 'robotiq_3finger' else ('flexion',):
            row = benchmark(hand, mode, args.object, args.steps, args.repeats)
            print(f'| {hand} | {mode} | {row["compile_s"]:.1f} | {row["eager_ms"]:.1f} | '
                  f'{row["compiled_ms"]:.1f} | {row["eager_ms"] / row["compiled_ms"]:.2f}x | '
                  f'{row["eager_energy"]:.2f} / {row["compiled_energy"]:.2f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
