"""benchmark_graph: end-to-end latency per stage for 16/64/256 candidates, and peak memory per node.

Starts the four installed nodes (as ``run_graph`` does), sends one warm-up plan, then ``--repeats`` plans
per candidate count on the shipped mug, and prints the median seconds of each stage and the peak resident
memory (VmHWM) of every node process and its workers. Figures, not assertions: run it on the machine
you care about.
"""
import argparse
from pathlib import Path
import statistics
import sys

import numpy as np

from .graph import example_cloud_path, Graph, plan_once, SERVICES, wait_for_services


def peak_memory_mb(pid: int) -> float:
    """Peak resident set (VmHWM) of a process and its child processes, MB (Linux /proc)."""
    total = 0.0
    for process_id in [pid] + _children(pid):
        try:
            for line in Path(f'/proc/{process_id}/status').read_text().splitlines():
                if line.startswith('VmHWM:'):
                    total += float(line.split()[1]) / 1024
        except FileNotFoundError:
            continue
    return total


def _children(pid: int) -> list:
    found = []
    for task in Path(f'/proc/{pid}/task').glob('*'):
        children_file = task / 'children'
        if children_file.exists():
            for child in children_file.read_text().split():
                found += [int(child)] + _children(int(child))
    return found


def main(argv=None) -> int:
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(prog='benchmark_graph', description=__doc__.split('\n')[0])
    parser.add_argument('--hand', default='allegro')
    parser.add_argument('--affordance', default='pour')
    parser.add_argument('--candidates', type=int, nargs='+', default=[16, 64, 256])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--logs', type=Path, default=Path('out/benchmark_logs'))
    args = parser.parse_args(argv)
    import rclpy
    points = np.load(example_cloud_path())['points']
    graph = Graph.start(args.logs, {'selector_node': ['--ros-args', '-p', 'max_candidates:=4096',
                                                      '-p', 'validate_timeout_s:=900.0']})
    rclpy.init()
    node = rclpy.create_node('dexgrasp_benchmark_graph')
    try:
        wait_for_services(node, SERVICES, 180.0, graph)
        plan_once(node, points, 'object', args.affordance, args.hand, 16, 0, 900.0)   # warm-up
        print(f'{"candidates":>10} {"sample":>8} {"segment":>8} {"validate":>9} {"select":>8} {"total":>8}  '
              'success')
        for count in args.candidates:
            rows = []
            for repeat in range(args.repeats):
                response = plan_once(node, points, 'object', args.affordance, args.hand, count, repeat, 900.0)
                rows.append(({t.stage: t.seconds for t in response.timings}, response.success))
            medians = {stage: statistics.median(r[0].get(stage, float('nan')) for r in rows)
                       for stage in ('sample', 'segment', 'validate', 'select', 'total')}
            successes = sum(ok for _, ok in rows)
            print(f'{count:>10} {medians["sample"]:>8.2f} {medians["segment"]:>8.2f} '
                  f'{medians["validate"]:>9.2f} {medians["select"]:>8.2f} {medians["total"]:>8.2f}  '
                  f'{successes}/{len(rows)}', flush=True)
        print('peak memory (VmHWM, node + workers):')
        for name, process, _ in graph.processes:
            print(f'  {name:<16} {peak_memory_mb(process.pid):8.0f} MB')
        return 0
    except (TimeoutError, RuntimeError) as error:
        print(f'benchmark_graph: {error}', file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        graph.stop()


if __name__ == '__main__':
    sys.exit(main())
