"""benchmark_graph: plan latency (p50/p95, per-stage medians), start-up and peak memory of the running graph.

Starts the four installed nodes one after the other, timing each from process start until its service is
listed (so one node's start-up does not slow another's), then plans on the procedural mug over a matrix of
hands x candidate counts x validation modes x cloud sizes, both validation modes in the same run (the
selector's ``validation`` parameter is switched between cells). The first plan on each (hand, cloud) is a
warm-up, reported apart: it pays the reconstruction, the convex decomposition (a fresh cache directory per
run) and the first MuJoCo scene. Then ``--steady-plans`` more plans of one request, with the resident memory
of every node process sampled every 10, say whether memory grows. Figures, not assertions::

    benchmark_graph --out out/benchmark_graph                   # the default matrix (below), ~20 min idle
    benchmark_graph --hands allegro --candidates 64 --cloud-sizes 2048 --repeats 3 --steady-plans 0  # quick
    benchmark_graph --design full --repeats 10 --out out/benchmark_graph_full      # the issue's whole matrix

``--design cross`` (default): every hand x candidate count x mode on the first cloud size, and every cloud
size x mode for the first hand at the middle candidate count. ``--design full``: the whole product.
Results go to ``--out`` as ``cells.jsonl`` (one line per finished cell: ``--resume`` skips those), then
``report.json`` and ``report.md``.
"""
import argparse
from dataclasses import asdict, dataclass
import itertools
import json
from pathlib import Path
import re
import statistics
import subprocess
import sys
import time

import numpy as np

from dexgrasp_hands.cloud_msgs import DEFAULT_CHECK

from .graph import example_cloud_path, Graph, NAMESPACE, NODES, node_executable, plan_once, SERVICES

HANDS = ('allegro', 'ezgripper', 'barrett', 'robotiq_3finger', 'shadowhand')   # allegro: the case
CANDIDATES = (16, 64, 256)
MODES = ('best_first', 'all')
SHIPPED_MUG_POINTS = 2048            # this size is the shipped examples/mug.npz itself
CLOUD_SIZES = (SHIPPED_MUG_POINTS, 1000, 10000, 100000)
MUG_SEED = [2026, 7, 0]              # scripts/make_example_inputs.py: the seed of the shipped mug
PLAN_TIMEOUT_S = 900.0
MEMORY_SAMPLE_EVERY = 10             # steady plans between memory samples
NODE_MODULES = {'sampler_node': 'dexgrasp_sampler.sampler_node',
                'physics_node': 'dexgrasp_physics.physics_node',
                'affordance_node': 'dexgrasp_affordance.affordance_node',
                'selector_node': 'dexgrasp_selector.selector_node'}
SERVICE_TYPES = {'sample_grasps': 'SampleGrasps', 'validate_grasps': 'ValidateGrasps',
                 'segment_affordance': 'SegmentAffordance', 'plan_functional_grasp': 'PlanFunctionalGrasp'}
HEAVY_IMPORTS = ('torch', 'open3d', 'trimesh', 'mujoco', 'scipy', 'matplotlib', 'rclpy', 'numpy', 'coacd',
                 'networkx', 'fpsample')


@dataclass(frozen=True)
class Cell:
    """One point of the matrix."""

    hand: str
    candidates: int
    mode: str
    cloud_points: int

    @property
    def key(self) -> str:
        """Return the name of the cell in cells.jsonl (for --resume)."""
        return f'{self.hand}/{self.candidates}/{self.mode}/{self.cloud_points}'


# ---------------------------------------------------------------------- inputs
def mug_cloud(n_points: int) -> np.ndarray:
    """Return the example mug with ``n_points`` points: the shipped file at 2048, else the same mug.

    Other sizes are uniform surface samples of the generator's mug (same seed as the shipped one), centred on
    the bounding box like the shipped cloud.
    """
    if n_points == SHIPPED_MUG_POINTS:
        return np.load(example_cloud_path())['points'].astype(np.float32)
    from dexgrasp_affordance.data.procedural import make_object
    from dexgrasp_affordance.data.shapes import sample_parts
    from dexgrasp_affordance.labels import SEEN_LABELS
    rng = np.random.default_rng(MUG_SEED)
    points, _ = sample_parts(make_object('mug', rng), n_points, rng, SEEN_LABELS)
    points = points.astype(np.float32)
    return points - (points.max(axis=0) + points.min(axis=0)) / 2


def matrix(hands, candidates, modes, cloud_sizes, design: str) -> list:
    """Return the cells to run, grouped by cloud and hand (so each pair's warm-up plan is done once)."""
    if design == 'full':
        combos = itertools.product(cloud_sizes, hands, candidates, modes)
        cells = [Cell(hand, count, mode, size) for size, hand, count, mode in combos]
    else:
        middle = candidates[len(candidates) // 2]
        grid = [Cell(hand, count, mode, cloud_sizes[0])
                for hand, count, mode in itertools.product(hands, candidates, modes)]
        sweep = [Cell(hands[0], middle, mode, size) for size in cloud_sizes[1:] for mode in modes]
        cells = grid + sweep
    return cells


# ---------------------------------------------------------------------- processes
def _status_kb(pid: int, field: str) -> float:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith(field + ':'):
                return float(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        pass
    return float('nan')


def _children(pid: int) -> list:
    found = []
    for task in Path(f'/proc/{pid}/task').glob('*'):
        children_file = task / 'children'
        try:
            listed = children_file.read_text().split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        for child in listed:
            found += [int(child)] + _children(int(child))
    return found


def _process_role(pid: int) -> str:
    try:
        command = Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
    except (FileNotFoundError, ProcessLookupError):
        return 'gone'
    if 'resource_tracker' in command:
        return 'resource_tracker'
    return 'worker' if 'spawn_main' in command or 'forkserver' in command else 'child'


def memory_mb(pid: int) -> dict:
    """Resident memory of a node process and each child: {'node': {...}, 'children': [...], totals}, MB."""
    def entry(process_id, role):
        return {'pid': process_id, 'role': role, 'rss_mb': _status_kb(process_id, 'VmRSS') / 1024,
                'hwm_mb': _status_kb(process_id, 'VmHWM') / 1024}
    node = entry(pid, 'node')
    children = [entry(child, _process_role(child)) for child in _children(pid)]
    everything = [node] + children
    return {'node': node, 'children': children,
            'total_rss_mb': sum(e['rss_mb'] for e in everything if e['rss_mb'] == e['rss_mb']),
            'total_hwm_mb': sum(e['hwm_mb'] for e in everything if e['hwm_mb'] == e['hwm_mb'])}


def peak_memory_mb(pid: int) -> float:
    """Peak resident set (VmHWM) of a process and its child processes, MB (Linux /proc)."""
    return memory_mb(pid)['total_hwm_mb']


def graph_memory(graph: Graph) -> dict:
    """memory_mb of every node of the graph, by node name."""
    return {name: memory_mb(process.pid) for name, process, _ in graph.processes}


def start_graph_timed(node, log_dir: Path, extra_args: dict, timeout_s: float) -> tuple:
    """Start the nodes one at a time; return (Graph, {node: {'listed_s', 'answers_s'}}).

    ``listed_s``: from process start until the graph lists its service; ``answers_s``: until it answers an
    empty request (which every node refuses at once), i.e. until it serves.
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    graph, ready = Graph([]), {}
    for (package, executable), service in zip(NODES, SERVICES):
        arguments = [str(node_executable(package, executable)), '--ros-args', '-r', f'__ns:={NAMESPACE}']
        arguments += list(extra_args.get(executable, []))
        log = open(log_dir / f'{executable}.log', 'w')
        started = time.monotonic()
        process = subprocess.Popen(arguments, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        graph.processes.append((executable, process, log))
        _wait_for_service(node, service, started + timeout_s, graph)
        listed_s = time.monotonic() - started
        _wait_for_answer(node, service, started + timeout_s)
        ready[executable] = {'listed_s': listed_s, 'answers_s': time.monotonic() - started}
        print(f'  {executable:<16} listed {listed_s:5.2f} s, answers {ready[executable]["answers_s"]:5.2f} s',
              flush=True)
    return graph, ready


def _wait_for_service(node, service: str, deadline: float, graph: Graph) -> None:
    import rclpy
    while time.monotonic() < deadline:
        if service in {name for name, _ in node.get_service_names_and_types()}:
            return
        if graph.dead():
            raise RuntimeError(f'node(s) exited during start-up: {graph.dead()} (see their logs)')
        rclpy.spin_once(node, timeout_sec=0.02)
    raise TimeoutError(f'{service} not up in time')


def _wait_for_answer(node, service: str, deadline: float) -> None:
    """Send empty requests (refused at once by every node) until one is answered."""
    import rclpy
    from dexgrasp_msgs import srv
    service_type = getattr(srv, SERVICE_TYPES[service.rsplit('/', 1)[-1]])
    client = node.create_client(service_type, service)
    try:
        while time.monotonic() < deadline:
            future = client.call_async(service_type.Request())
            rclpy.spin_until_future_complete(node, future, timeout_sec=1.0)
            if future.done():
                return
            client.remove_pending_request(future)
        raise TimeoutError(f'{service} listed but not answering')
    finally:
        node.destroy_client(client)


def import_seconds(module: str) -> dict:
    """Return the total import seconds of ``module`` and of its heaviest packages (``-X importtime``)."""
    finished = subprocess.run([sys.executable, '-X', 'importtime', '-c', f'import {module}'],
                              capture_output=True, text=True, check=False)
    cumulative = {}
    for line in finished.stderr.splitlines():
        match = re.match(r'import time:\s+\d+ \|\s+(\d+) \|( *)(\S+)', line)
        if match:
            name = match.group(3)
            top = name.split('.')[0]
            if top in HEAVY_IMPORTS and name == top:      # a package's first import carries its whole cost
                cumulative[top] = cumulative.get(top, 0.0) + int(match.group(1)) / 1e6
            if name == module:
                cumulative['(total)'] = int(match.group(1)) / 1e6
    return dict(sorted(cumulative.items(), key=lambda item: -item[1]))


# ---------------------------------------------------------------------- plans
def set_validation(node, mode: str) -> None:
    """Switch the selector's ``validation`` parameter (takes effect from the next plan)."""
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    client = node.create_client(SetParameters, f'{NAMESPACE}/selector_node/set_parameters')
    if not client.wait_for_service(timeout_sec=30.0):
        raise RuntimeError('selector_node/set_parameters is not available')
    value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=mode)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name='validation', value=value)]))
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    if not future.done() or not future.result().results[0].successful:
        raise RuntimeError(f'could not set validation to {mode!r}')
    node.destroy_client(client)


def one_plan(node, points: np.ndarray, hand: str, candidates: int, seed: int, affordance: str) -> dict:
    """Plan once; return the wall time, the stage timings, success, how many were validated, the message."""
    started = time.monotonic()
    response = plan_once(node, points, 'object', affordance, hand, candidates, seed, PLAN_TIMEOUT_S)
    wall_s = time.monotonic() - started
    validated = re.search(r'validated (\d+) of', response.message)
    return {'wall_s': wall_s, 'success': bool(response.success), 'seed': seed,
            'stages': {t.stage: float(t.seconds) for t in response.timings},
            'validated': int(validated.group(1)) if validated else None,
            'message': response.message[:300]}


def percentile(values: list, q: float) -> float:
    """Return the nearest-rank percentile ``q`` (0..100) of a list; NaN when it is empty."""
    if not values:
        return float('nan')
    ordered = sorted(values)
    return ordered[max(0, int(np.ceil(q / 100 * len(ordered))) - 1)]


def summarize(cell: Cell, plans: list) -> dict:
    """Return the row of a cell: p50/p95 of the wall time, per-stage medians, successes, validated counts."""
    walls = [p['wall_s'] for p in plans]
    stages = {stage: statistics.median(p['stages'][stage] for p in plans if stage in p['stages'])
              for stage in ('sample', 'segment', 'validate', 'select', 'total')
              if any(stage in p['stages'] for p in plans)}
    validated = [p['validated'] for p in plans if p['validated'] is not None]
    return {'cell': asdict(cell), 'key': cell.key, 'plans': plans, 'n': len(plans),
            'successes': sum(p['success'] for p in plans), 'p50_s': percentile(walls, 50),
            'p95_s': percentile(walls, 95), 'stage_medians_s': stages,
            'validated_median': statistics.median(validated) if validated else None,
            'points_used': min(cell.cloud_points, DEFAULT_CHECK.max_points)}


def run_cell(node, cell: Cell, points: np.ndarray, repeats: int, affordance: str) -> dict:
    """``repeats`` plans of one cell, seeds 0..repeats-1 (the same seeds in every cell)."""
    plans = [one_plan(node, points, cell.hand, cell.candidates, seed, affordance) for seed in range(repeats)]
    return summarize(cell, plans)


def steady_memory(node, graph: Graph, points: np.ndarray, hand: str, candidates: int, plans: int,
                  affordance: str) -> dict:
    """``plans`` plans of one request (seed varies); every node's resident memory every 10 plans."""
    samples, walls = [], []
    for index in range(1, plans + 1):
        walls.append(one_plan(node, points, hand, candidates, index % 10, affordance)['wall_s'])
        if index % MEMORY_SAMPLE_EVERY == 0:
            memory = graph_memory(graph)
            samples.append({'plans': index, 'rss_mb': {n: m['total_rss_mb'] for n, m in memory.items()},
                            'node_rss_mb': {n: m['node']['rss_mb'] for n, m in memory.items()}})
            rss = ', '.join(f'{n} {m["total_rss_mb"]:.0f} MB' for n, m in memory.items())
            print(f'  steady {index}/{plans}: {rss}', flush=True)
    return {'hand': hand, 'candidates': candidates, 'plans': plans, 'samples': samples,
            'p50_s': percentile(walls, 50), 'p95_s': percentile(walls, 95)}


# ---------------------------------------------------------------------- report
def _fmt(value, digits=2) -> str:
    if value is None or value != value:
        return '-'
    return f'{value:.{digits}f}'


def markdown_report(report: dict) -> str:
    """Return the report as markdown tables."""
    lines = [f'# benchmark_graph ({report["started"]}, {report["machine"]})', '',
             f'Command: `{report["command"]}`', '']
    for section in (_startup_section, _warmup_section, _cells_section, _speedup_section, _memory_section,
                    _steady_section):
        lines += section(report) + ['']
    return '\n'.join(lines)


def _startup_section(report: dict) -> list:
    lines = ['## Start-up, one node at a time (from process start)', '',
             '| node | service listed s | answers s | import of the node module s | heaviest imports (s) |',
             '|---|---:|---:|---:|---|']
    for name, ready in report['ready_s'].items():
        imports = report['imports'].get(name, {})
        heavy = ', '.join(f'{k} {v:.2f}' for k, v in imports.items() if k != '(total)' and v >= 0.05)
        lines.append(f'| {name} | {ready["listed_s"]:.2f} | {ready["answers_s"]:.2f} | '
                     f'{_fmt(imports.get("(total)"))} | {heavy} |')
    return lines


def _warmup_section(report: dict) -> list:
    lines = ['## First plan on each (hand, cloud): cold reconstruction, decomposition and scenes', '',
             '| hand | cloud points | wall s | validate s | ok |', '|---|---:|---:|---:|---|']
    for warm in report['warmups']:
        plan = warm['plan']
        lines.append(f'| {warm["hand"]} | {warm["cloud_points"]} | {plan["wall_s"]:.2f} | '
                     f'{_fmt(plan["stages"].get("validate"))} | {plan["success"]} |')
    return lines


def _cells_section(report: dict) -> list:
    stages = ('sample', 'segment', 'validate', 'select')
    lines = ['## Plans (wall time at the client; stage medians from the response)', '',
             '| hand | cand. | mode | cloud (used) | ok | p50 s | p95 s | ' + ' | '.join(stages)
             + ' | validated |', '|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
    for row in report['cells']:
        cell, medians = row['cell'], row['stage_medians_s']
        lines.append(f'| {cell["hand"]} | {cell["candidates"]} | {cell["mode"]} | {cell["cloud_points"]} '
                     f'({row["points_used"]}) | {row["successes"]}/{row["n"]} | {row["p50_s"]:.2f} | '
                     f'{row["p95_s"]:.2f} | ' + ' | '.join(_fmt(medians.get(s)) for s in stages)
                     + f' | {_fmt(row["validated_median"], 0)} |')
    return lines


def _speedup_section(report: dict) -> list:
    lines = ['## best-first against all (same hand, candidates, cloud; p50)', '',
             '| hand | cand. | cloud | best-first p50 s | all p50 s | speed-up |',
             '|---|---:|---:|---:|---:|---:|']
    for pair in speedups(report['cells']):
        lines.append(f'| {pair["hand"]} | {pair["candidates"]} | {pair["cloud_points"]} | '
                     f'{pair["best_first_p50_s"]:.2f} | {pair["all_p50_s"]:.2f} | {pair["speedup"]:.1f}x |')
    return lines


def _memory_section(report: dict) -> list:
    lines = ['## Peak memory at the end (VmHWM, MB)', '',
             '| node | node process | children | node + children |', '|---|---:|---|---:|']
    for name, memory in report['memory_end'].items():
        children = ', '.join(f'{c["role"]} {c["hwm_mb"]:.0f}' for c in memory['children']) or '-'
        lines.append(f'| {name} | {memory["node"]["hwm_mb"]:.0f} | {children} | '
                     f'{memory["total_hwm_mb"]:.0f} |')
    return lines


def _steady_section(report: dict) -> list:
    steady = report.get('steady')
    if not steady or not steady['samples']:
        return []
    first, last = steady['samples'][0], steady['samples'][-1]
    lines = [f'## Steady: {steady["plans"]} plans ({steady["hand"]}, {steady["candidates"]} candidates, '
             f'best-first): p50 {steady["p50_s"]:.2f} s, p95 {steady["p95_s"]:.2f} s; resident memory '
             '(node + children, MB)', '',
             f'| node | after {first["plans"]} plans | after {last["plans"]} | growth |',
             '|---|---:|---:|---:|']
    for name in first['rss_mb']:
        growth = last['rss_mb'][name] - first['rss_mb'][name]
        lines.append(f'| {name} | {first["rss_mb"][name]:.0f} | {last["rss_mb"][name]:.0f} | {growth:+.0f} |')
    return lines


def speedups(cells: list) -> list:
    """best-first p50 against all p50 for every (hand, candidates, cloud) measured in both modes."""
    by_key = {(r['cell']['hand'], r['cell']['candidates'], r['cell']['cloud_points'], r['cell']['mode']): r
              for r in cells}
    pairs = []
    for (hand, count, size, mode), row in by_key.items():
        other = by_key.get((hand, count, size, 'all'))
        if mode == 'best_first' and other is not None:
            pairs.append({'hand': hand, 'candidates': count, 'cloud_points': size,
                          'best_first_p50_s': row['p50_s'], 'all_p50_s': other['p50_s'],
                          'speedup': other['p50_s'] / row['p50_s']})
    return pairs


# ---------------------------------------------------------------------- main
def parse_args(argv=None):
    """Parse the command line."""
    parser = argparse.ArgumentParser(prog='benchmark_graph', description=__doc__.split('\n')[0])
    parser.add_argument('--hands', nargs='+', default=list(HANDS))
    parser.add_argument('--candidates', type=int, nargs='+', default=list(CANDIDATES))
    parser.add_argument('--modes', nargs='+', choices=MODES, default=list(MODES))
    parser.add_argument('--cloud-sizes', type=int, nargs='+', default=list(CLOUD_SIZES),
                        help=f'points per cloud; {SHIPPED_MUG_POINTS} is the shipped mug; the first is the '
                             'grid\'s')
    parser.add_argument('--design', choices=('cross', 'full'), default='cross')
    parser.add_argument('--repeats', type=int, default=5, help='plans per cell (seeds 0..repeats-1)')
    parser.add_argument('--steady-plans', type=int, default=100,
                        help='plans of the first hand, middle candidate count, best-first, for memory growth')
    parser.add_argument('--affordance', default='pour')
    parser.add_argument('--out', type=Path, default=Path('out/benchmark_graph'))
    parser.add_argument('--resume', action='store_true', help='skip the cells already in --out/cells.jsonl')
    parser.add_argument('--physics-workers', type=int, default=0, help='0: one per core (the node default)')
    parser.add_argument('--no-imports', action='store_true', help='skip the -X importtime profile')
    return parser.parse_args(argv)


def _done_cells(path: Path, resume: bool) -> dict:
    if not resume or not path.exists():
        path.unlink(missing_ok=True)
        return {}
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {row['key']: row for row in rows}


def _node_arguments(args, cache_dir: Path) -> dict:
    return {'selector_node': ['-p', 'max_candidates:=4096', '-p', f'validate_timeout_s:={PLAN_TIMEOUT_S}',
                              '-p', f'max_validated:={max(args.candidates)}'],
            'physics_node': ['-p', f'cache_dir:={cache_dir}', '-p', f'workers:={args.physics_workers}']}


def _run_matrix(node, graph, cells, done, args, cells_file: Path) -> tuple:
    """Run the cells not yet done; return (rows in matrix order, warm-up plans)."""
    rows, warmups, warmed, mode = [], [], set(), None
    clouds = {}
    started = time.monotonic()
    for index, cell in enumerate(cells, 1):
        if cell.key in done:
            rows.append(done[cell.key])
            continue
        points = clouds.setdefault(cell.cloud_points, mug_cloud(cell.cloud_points))
        if (cell.hand, cell.cloud_points) not in warmed:
            warmed.add((cell.hand, cell.cloud_points))
            plan = one_plan(node, points, cell.hand, min(args.candidates), 0, args.affordance)
            warmups.append({'hand': cell.hand, 'cloud_points': cell.cloud_points, 'plan': plan})
            print(f'  warm-up {cell.hand} {cell.cloud_points} points: {plan["wall_s"]:.2f} s', flush=True)
        if cell.mode != mode:
            set_validation(node, cell.mode)
            mode = cell.mode
        row = run_cell(node, cell, points, args.repeats, args.affordance)
        rows.append(row)
        with cells_file.open('a') as stream:
            stream.write(json.dumps(row) + '\n')
        elapsed = time.monotonic() - started
        print(f'[{index}/{len(cells)}] {cell.key}: {row["successes"]}/{row["n"]} ok, '
              f'p50 {row["p50_s"]:.2f} s, p95 {row["p95_s"]:.2f} s, '
              f'validated {_fmt(row["validated_median"], 0)}  '
              f'({elapsed / 60:.1f} min)', flush=True)
    return rows, warmups


def main(argv=None) -> int:
    """Run the benchmark; write cells.jsonl, report.json and report.md to --out."""
    args = parse_args(argv)
    import rclpy
    args.out.mkdir(parents=True, exist_ok=True)
    cells = matrix(args.hands, args.candidates, args.modes, args.cloud_sizes, args.design)
    cells_file = args.out / 'cells.jsonl'
    done = _done_cells(cells_file, args.resume)
    print(f'{len(cells)} cells x {args.repeats} plans ({len(done)} done before); results in {args.out}/',
          flush=True)
    report = {'started': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()), 'command': ' '.join(sys.argv),
              'machine': f'{subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()} cores',
              'imports': {}}
    if not args.no_imports:
        print('import profile (python -X importtime):', flush=True)
        for name, module in NODE_MODULES.items():
            report['imports'][name] = import_seconds(module)
            print(f'  {name:<16} {report["imports"][name].get("(total)", float("nan")):5.2f} s', flush=True)
    rclpy.init()
    node = rclpy.create_node('dexgrasp_benchmark_graph')
    graph = Graph([])
    try:
        print('start-up, one node at a time:', flush=True)
        graph, report['ready_s'] = start_graph_timed(node, args.out / 'logs',
                                                     _node_arguments(args, args.out / 'cache'), 180.0)
        report['memory_start'] = graph_memory(graph)
        report['cells'], report['warmups'] = _run_matrix(node, graph, cells, done, args, cells_file)
        report['memory_matrix'] = graph_memory(graph)
        if args.steady_plans:
            set_validation(node, 'best_first')
            middle = args.candidates[len(args.candidates) // 2]
            report['steady'] = steady_memory(node, graph, mug_cloud(args.cloud_sizes[0]), args.hands[0],
                                             middle, args.steady_plans, args.affordance)
        report['memory_end'] = graph_memory(graph)
    except (TimeoutError, RuntimeError) as error:
        print(f'benchmark_graph: {error}', file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        graph.stop()
    (args.out / 'report.json').write_text(json.dumps(report, indent=1))
    (args.out / 'report.md').write_text(markdown_report(report))
    print(markdown_report(report))
    return 0


if __name__ == '__main__':
    sys.exit(main())
