"""crosscheck_reconstruction: do verdicts on a collision model of a cloud hold on the true mesh.

    crosscheck_reconstruction [--objects A B ...] [--hands allegro shadowhand] [--grasps 16] [--views 2]
                              [--models voxels convex-hull poisson] [--out out/crosscheck_reconstruction]
                              [--guidance none|guided|refine|guided+refine ...]

For every object, cloud and hand: the shipped sampler samples ``--grasps`` grasps from the cloud (as the
graph would), the Physics Discriminator judges them on each collision model of the cloud and on the true
mesh. Clouds: one full cloud (``--points`` Poisson-disk samples of the true surface, a fused scan) and
``--views`` single depth views (``dexgrasp_hands.camera``, 160 x 120 pixels, 60 degrees, 0.5 m away, 30
degrees above the object, default sensor noise, points in the object frame, the camera position given as
viewpoint). Reported per (cloud kind, hand, model): false-pass rate (judged valid on the model, invalid
on the mesh, over all judged valid on the model), recall (valid on both over valid on the mesh), Chamfer
distance of the model's surface to the mesh, seconds from cloud to prepared object (collision model,
surface samples for the refinement, CoACD where the model needs it) per cloud.

The ``mesh-1mm`` row is the noise floor: the true mesh, each grasp moved by 1 mm in a random direction.

``--guidance`` (and the other options of ``dexgrasp_sampler.guidance.add_guidance_arguments``) samples
with collision guidance; the seed does not depend on it, so guided and unguided rows of one (object, cloud,
hand) start from the same noise. A row records its guidance (``guidance_label``; rows without one are
unguided) and the rows of different guidance are different rows. The report shows one guidance (the
run's ``--guidance``) unless ``--compare-guidance A B ...`` puts several side by side (a guidance column
and the mean depth of the grasps in the model); ``--rows-from`` adds the rows of other rows files to the
report (read only, e.g. the unguided rows of an earlier ``--out``).

Rows go to ``<out>/rows.jsonl`` as they are made; a rerun with the same ``--out`` skips the rows it has
(resumable). ``<out>/table.md`` and ``<out>/crosscheck.png`` are written from all rows at the end.
"""
import argparse
from dataclasses import asdict, dataclass, field
import json
from pathlib import Path
import time
import zlib

import numpy as np

from dexgrasp_hands.camera import benchmark_view
from dexgrasp_hands.hand_specs import hand_spec
from dexgrasp_hands.objects import load_object, sample_object_cloud

from dexgrasp_sampler.guidance import add_guidance_arguments, GUIDANCE_MODES, GuidanceConfig, \
    guidance_from_arguments, UNGUIDED

from .cloud_models import COLLISION_MODELS
from .params import PhysicsParams
from .reconstruction import chamfer_mm, ReconstructionError
from .validator import PhysicsValidator

# Four of the MultiDex test objects and four meshes the sampler never saw (not in the split), in the order
# of the README's two runs (the first four, then all eight: the rows file resumes).
DEFAULT_OBJECTS = ('contactdb+water_bottle', 'ycb+pear', 'contactdb+mug', 'ycb+mug',
                   'contactdb+rubber_duck', 'contactdb+camera', 'contactdb+cup', 'ycb+windex_bottle')
VIEW_FIRST_AZIMUTH_DEG = 30.0     # the first single view's azimuth; the others evenly around the object
# The noise floor: the true mesh itself, with every grasp moved 1 mm in a random direction. No model of a
# cloud is better than a millimetre, so no model can agree with the mesh better than this does.
MESH_SHIFTED, SHIFT_M = 'mesh-1mm', 0.001


def guidance_label(config: GuidanceConfig) -> str:
    """Return the name a row records for ``config``: its mode, then the settings that differ from the default.

    ``guided+refine`` for the default settings of that mode, ``refine(refine_steps=5,margin_m=0.002)``
    otherwise; ``none`` for the unguided sampler whatever the other settings (they do nothing there).
    """
    if not config.active:
        return 'none'
    default = GuidanceConfig(mode=config.mode).as_dict()
    changed = [f'{key}={value:g}' if isinstance(value, float) else f'{key}={value}'
               for key, value in config.as_dict().items() if key != 'mode' and value != default[key]]
    return config.mode + (f'({",".join(changed)})' if changed else '')


def _guidance_order(label: str) -> tuple:
    """Sort key of a guidance label: the modes in GUIDANCE_MODES order (none first), then the settings."""
    mode = label.split('(')[0]
    return (GUIDANCE_MODES.index(mode) if mode in GUIDANCE_MODES else len(GUIDANCE_MODES), label)


def shifted(grasps, distance_m: float, seed: int):
    """Return a copy of ``grasps`` with each hand moved by ``distance_m`` in a random direction (seeded)."""
    direction = np.random.default_rng(seed).normal(size=(len(grasps), 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    moved = grasps.subset(np.arange(len(grasps)))
    moved.translation = moved.translation + distance_m * direction
    return moved


@dataclass
class Row:
    """The verdicts of one (object, cloud, hand, collision model)."""

    object_name: str
    view: str                 # 'full' or 'view<k>'
    hand: str
    model: str
    method: str
    points: int
    truth_valid: list
    model_valid: list
    chamfer_mm: float
    build_s: float            # cloud -> prepared object (model, surface samples, CoACD where used)
    error: str = ''
    truth_displacement_mm: list = field(default_factory=list)    # per grasp, the largest of the six
    model_displacement_mm: list = field(default_factory=list)
    model_penetration_mm: list = field(default_factory=list)
    guidance: str = 'none'    # guidance_label of the sampler's collision guidance; rows made before: none
    truth_penetration_mm: list = field(default_factory=list)    # per grasp, deepest point in the true mesh

    @property
    def key(self) -> tuple:
        """Return (object, view, hand, model, guidance): what a resumed run skips."""
        return (self.object_name, self.view, self.hand, self.model, self.guidance)


def object_clouds(mesh, n_points: int, n_views: int, seed: int = 0) -> list:
    """Return [(view name, points (N, 3) in the object frame, viewpoint or None)]: full, then single views."""
    clouds = [('full', sample_object_cloud(mesh, n_points, seed).points.astype(np.float64), None)]
    for k in range(n_views):
        view = benchmark_view(mesh, VIEW_FIRST_AZIMUTH_DEG + 360.0 * k / max(n_views, 1), seed=seed + k)
        clouds.append((f'view{k}', view.points('object'), view.eye))
    return clouds


def read_rows(path: Path) -> list:
    """Return the rows stored in ``path`` (a JSON object per line), [] when it does not exist."""
    if not path.exists():
        return []
    return [Row(**json.loads(line)) for line in path.read_text().splitlines() if line.strip()]


def merge_rows(*row_lists) -> list:
    """Return the rows of all lists, the first of each key only (a rows file read twice counts once)."""
    seen, merged = set(), []
    for rows in row_lists:
        for row in rows:
            if row.key not in seen:
                seen.add(row.key)
                merged.append(row)
    return merged


def model_verdicts(row: Row, threshold_m: float | None = None) -> np.ndarray:
    """Return the verdicts on the model; with ``threshold_m``, also refused above that displacement."""
    judged = np.asarray(row.model_valid, dtype=bool)
    if threshold_m is not None and len(row.model_displacement_mm) == len(judged):
        judged = judged & (np.asarray(row.model_displacement_mm) < threshold_m * 1000)
    return judged


def summarize(rows: list, threshold_m: float | None = None) -> list:
    """Aggregate rows per (cloud kind, hand, model): [dict] with counts, rates, Chamfer, build time.

    ``threshold_m``: judge the model's grasps with this displacement limit instead of the protocol's
    (a stricter rule for an uncertain model; the true mesh keeps the protocol's).
    """
    groups = {}
    for row in rows:
        kind = 'full' if row.view == 'full' else 'single'
        groups.setdefault((kind, row.hand, row.model, row.guidance), []).append(row)
    summary = []
    for (kind, hand, model, guidance), group in sorted(
            groups.items(), key=lambda item: (*item[0][:3], _guidance_order(item[0][3]))):
        ok = [r for r in group if not r.error]
        truth = np.concatenate([r.truth_valid for r in ok]).astype(bool) if ok else np.zeros(0, bool)
        judged = (np.concatenate([model_verdicts(r, threshold_m) for r in ok]) if ok
                  else np.zeros(0, bool))
        passes, truth_passes = int(judged.sum()), int(truth.sum())
        false_passes = int((judged & ~truth).sum())
        depth = [d for r in ok for d in r.model_penetration_mm]
        summary.append(dict(
            kind=kind, hand=hand, model=model, guidance=guidance, clouds=len(group),
            failed_clouds=len(group) - len(ok), depth_mm=float(np.mean(depth)) if depth else float('nan'),
            grasps=len(truth), truth_valid=truth_passes, model_valid=passes, false_passes=false_passes,
            false_pass_rate=false_passes / passes if passes else float('nan'),
            recall=int((judged & truth).sum()) / truth_passes if truth_passes else float('nan'),
            agreement=float((judged == truth).mean()) if len(truth) else float('nan'),
            chamfer_mm=float(np.mean([r.chamfer_mm for r in ok])) if ok else float('nan'),
            build_s=float(np.mean([r.build_s for r in ok])) if ok else float('nan')))
    return summary


def _mm(values_m: np.ndarray) -> list:
    return [round(float(v) * 1000, 3) for v in values_m]


def _percent(value: float) -> str:
    return 'n/a' if np.isnan(value) else f'{value * 100:.0f} %'


def markdown_table(summary: list, guidance_column: bool = False) -> str:
    """Return the summary as a Markdown table, a line per (cloud kind, hand, model[, guidance]).

    ``guidance_column``: a guidance column after the model and the mean depth of the grasps in the model
    (``mesh-1mm``: in the true mesh, moved 1 mm) after the agreement.
    """
    header = ['clouds', 'hand', 'model'] + (['guidance'] if guidance_column else []) + [
        'grasps', 'valid on mesh', 'valid on model', 'false passes', 'recall', 'agreement'] + (
        ['depth in model (mm)'] if guidance_column else []) + ['Chamfer (mm)', 'prepare (s/cloud)']
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for s in summary:
        failed = f' ({s["failed_clouds"]} failed)' if s['failed_clouds'] else ''
        cells = [f'{s["kind"]} ({s["clouds"]}{failed})', s['hand'], s['model']] + (
            [s['guidance']] if guidance_column else []) + [
            s['grasps'], s['truth_valid'], s['model_valid'],
            f'{s["false_passes"]} ({_percent(s["false_pass_rate"])})', _percent(s['recall']),
            _percent(s['agreement'])] + ([f'{s["depth_mm"]:.1f}'] if guidance_column else []) + [
            f'{s["chamfer_mm"]:.2f}', f'{s["build_s"]:.2f}']
        lines.append('| ' + ' | '.join(str(c) for c in cells) + ' |')
    return '\n'.join(lines)


def pooled(summary: list) -> list:
    """Pool the hands: [dict] per (cloud kind, model)."""
    groups = {}
    for s in summary:
        groups.setdefault((s['kind'], s['model'], s['guidance']), []).append(s)
    result = []
    for (kind, model, guidance), group in sorted(
            groups.items(), key=lambda item: (*item[0][:2], _guidance_order(item[0][2]))):
        passes = sum(s['model_valid'] for s in group)
        truth = sum(s['truth_valid'] for s in group)
        false_passes = sum(s['false_passes'] for s in group)
        true_passes = passes - false_passes
        weights = [s['grasps'] for s in group]
        depths = [s['depth_mm'] for s in group]
        result.append(dict(kind=kind, hand='all', model=model, guidance=guidance, clouds=group[0]['clouds'],
                           failed_clouds=group[0]['failed_clouds'], grasps=sum(s['grasps'] for s in group),
                           truth_valid=truth, model_valid=passes, false_passes=false_passes,
                           false_pass_rate=false_passes / passes if passes else float('nan'),
                           recall=true_passes / truth if truth else float('nan'),
                           agreement=float(np.average([s['agreement'] for s in group], weights=weights)),
                           depth_mm=(float(np.average(depths, weights=weights))
                                     if not np.isnan(depths).any() else float('nan')),
                           chamfer_mm=float(np.mean([s['chamfer_mm'] for s in group])),
                           build_s=float(np.mean([s['build_s'] for s in group]))))
    return result


def plot(summary: list, path: Path) -> None:
    """Bars of false-pass rate and recall per (cloud kind, model), hands pooled, with the goals."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows = pooled(summary)
    several = len({r['guidance'] for r in rows}) > 1
    labels = [f'{r["kind"]}\n{r["model"]}' + (f'\n{r["guidance"]}' if several else '') for r in rows]
    x = np.arange(len(rows))
    figure, ax = plt.subplots(figsize=(max(6, 1.2 * len(rows)), 4))
    ax.bar(x - 0.2, [r['false_pass_rate'] * 100 for r in rows], 0.4, label='false passes')
    ax.bar(x + 0.2, [r['recall'] * 100 for r in rows], 0.4, label='recall')
    for goal, style, name in ((10, ':', 'goal: false passes, full'), (15, '--', 'goal: false passes, single'),
                              (80, '-.', 'goal: recall')):
        ax.axhline(goal, color='k', linestyle=style, linewidth=0.8, label=name)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel('% of grasps')
    ax.set_title('verdicts on a collision model of a cloud vs on the true mesh', fontsize=10)
    ax.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--objects', nargs='+', default=list(DEFAULT_OBJECTS))
    parser.add_argument('--hands', nargs='+', default=['allegro', 'shadowhand'])
    parser.add_argument('--grasps', type=int, default=16, help='sampled grasps per (object, cloud, hand)')
    parser.add_argument('--views', type=int, default=2, help='single depth views per object')
    parser.add_argument('--points', type=int, default=2048, help='points of the full cloud')
    measured = [m for m in COLLISION_MODELS if m != 'auto']      # auto is one of them per cloud kind
    parser.add_argument('--models', nargs='+', default=measured + [MESH_SHIFTED],
                        choices=COLLISION_MODELS + (MESH_SHIFTED,),
                        help=f'{MESH_SHIFTED}: the true mesh, every grasp moved by 1 mm (the noise floor)')
    parser.add_argument('--workers', type=int, default=1)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--checkpoint', default=None, help='sampler checkpoint (default: the shipped one)')
    parser.add_argument('--cache-dir', default=None)
    parser.add_argument('--out', type=Path, default=Path('out/crosscheck_reconstruction'))
    parser.add_argument('--model-threshold-m', type=float, default=None,
                        help='in the table, judge the models with this displacement limit (default: the '
                             "protocol's 2 cm; the true mesh always keeps it)")
    parser.add_argument('--report-only', action='store_true', help='write the table from the rows file only')
    parser.add_argument('--paired', action='store_true',
                        help='with --report-only: only the (object, cloud, hand) that every --models has '
                             '(under every --compare-guidance)')
    add_guidance_arguments(parser, UNGUIDED)
    parser.add_argument('--compare-guidance', nargs='+', default=None, metavar='LABEL',
                        help='report these guidance labels side by side (a guidance column); default: only '
                             'the rows of --guidance')
    parser.add_argument('--rows-from', nargs='+', type=Path, default=[], metavar='ROWS_JSONL',
                        help='also report the rows of these rows files (read only; not used for resuming)')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    """Entry point of ``crosscheck_reconstruction``."""
    from tqdm import tqdm
    from dexgrasp_sampler.sampler import GraspSampler
    args = _arguments(argv)
    guidance = guidance_from_arguments(args)
    label = guidance_label(guidance)
    shown = args.compare_guidance or [label]
    args.out.mkdir(parents=True, exist_ok=True)
    rows_path = args.out / 'rows.jsonl'
    rows = read_rows(rows_path)
    done = {row.key for row in rows}
    if args.report_only:
        return _report(rows, args, rows_path, shown)
    hands = [hand_spec(h).name for h in args.hands]
    sampler = GraspSampler(args.checkpoint)
    validator = PhysicsValidator(PhysicsParams(), workers=args.workers, cache_dir=args.cache_dir)
    bar = tqdm(total=len(args.objects) * (1 + args.views) * len(hands) * len(args.models), unit='row')
    try:
        for name in args.objects:
            truth_mesh = load_object(name).mesh
            truth = None
            for view, points, viewpoint in object_clouds(truth_mesh, args.points, args.views, args.seed):
                todo = [(h, m) for h in hands for m in args.models if (name, view, h, m, label) not in done]
                bar.update(len(hands) * len(args.models) - len(todo))
                if not todo:
                    continue
                if truth is None:
                    truth = validator.prepare_object(mesh=truth_mesh)
                models = {}
                for model in sorted({m for _, m in todo} - {MESH_SHIFTED}):
                    started = time.perf_counter()
                    try:
                        target = validator.prepare_object(cloud=points, viewpoint=viewpoint,
                                                          collision_model=model)
                        models[model] = (target, time.perf_counter() - started,
                                         chamfer_mm(target.mesh, truth_mesh), '')
                    except (ReconstructionError, ValueError) as error:
                        models[model] = (None, time.perf_counter() - started, float('nan'), str(error))
                models[MESH_SHIFTED] = (truth, 0.0, 0.0, '')
                for hand in sorted({h for h, _ in todo}):
                    seed = args.seed * 1000 + zlib.crc32(f'{name}/{view}/{hand}'.encode()) % 1000
                    grasps = sampler.sample(points, hand, args.grasps, seed=seed, object_name=name,
                                            guidance=guidance).grasps
                    on_truth = validator.validate(grasps, truth)[0].extras
                    truth_valid = on_truth['valid']
                    for model in [m for h, m in todo if h == hand]:
                        target, build_s, chamfer, error = models[model]
                        judged, displacement, penetration, method = np.zeros(len(grasps), bool), [], [], ''
                        if target is not None:
                            moved = shifted(grasps, SHIFT_M, seed) if model == MESH_SHIFTED else grasps
                            on_model = validator.validate(moved, target)[0].extras
                            judged = on_model['valid']
                            method = target.reconstruction or f'true mesh, grasps moved {SHIFT_M * 1000:g} mm'
                            displacement = _mm(on_model['displacement_m'].max(axis=1))
                            penetration = _mm(on_model['penetration_m'])
                        row = Row(name, view, hand, model, method, len(points),
                                  truth_valid.astype(int).tolist(), judged.astype(int).tolist(), chamfer,
                                  build_s, error, _mm(on_truth['displacement_m'].max(axis=1)), displacement,
                                  penetration, label, _mm(on_truth['penetration_m']))
                        with rows_path.open('a') as stream:
                            stream.write(json.dumps(asdict(row)) + '\n')
                        rows.append(row)
                        bar.update(1)
    finally:
        bar.close()
        validator.close()
    return _report(rows, args, rows_path, shown)


def paired(rows: list, models: list, guidances: list | None = None) -> list:
    """Keep the rows of the (object, cloud, hand) that have a row of every one of ``models``.

    ``guidances``: of every model under every one of these guidance labels (and only those rows);
    None: whatever guidance the rows have, each (model) once is enough.
    """
    wanted = {(m, g) for m in models for g in guidances} if guidances is not None else None
    have = {}
    for row in rows:
        found = row.model if wanted is None else (row.model, row.guidance)
        have.setdefault((row.object_name, row.view, row.hand), set()).add(found)
    complete = {key for key, found in have.items() if (wanted or set(models)) <= found}
    return [r for r in rows if (r.object_name, r.view, r.hand) in complete and r.model in models
            and (guidances is None or r.guidance in guidances)]


def select_guidance(rows: list, guidances: list) -> list:
    """Keep the rows made with one of the guidance labels ``guidances``."""
    return [r for r in rows if r.guidance in guidances]


def _report(rows: list, args, rows_path: Path, guidances: list) -> int:
    """Write the table and the picture of ``rows`` and those of ``--rows-from`` under ``guidances``."""
    rows = merge_rows(rows, *[read_rows(path) for path in args.rows_from])
    rows = select_guidance(rows, guidances)
    if args.paired:
        rows = paired(rows, args.models, guidances)
    threshold_m, out = args.model_threshold_m, args.out
    summary = summarize(rows, threshold_m)
    table = markdown_table(summary + pooled(summary), guidance_column=len(guidances) > 1)
    suffix = '' if threshold_m is None else f'_{threshold_m * 1000:g}mm'
    if len(guidances) > 1 or guidances != ['none']:
        suffix += '_' + '_vs_'.join(g.replace('+', '-').replace('(', '-').strip(')').replace(',', '-')
                                    .replace('=', '') for g in guidances)
    (out / f'table{suffix}.md').write_text(table + '\n')
    plot(summary, out / f'crosscheck{suffix}.png')
    sources = ', '.join(str(p) for p in [rows_path, *args.rows_from])
    print(table)
    print(f'wrote {out / f"table{suffix}.md"}, {out / f"crosscheck{suffix}.png"} from {sources}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
