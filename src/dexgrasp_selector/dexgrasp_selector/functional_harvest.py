"""select_functional_grasps: the harvested grasps that a task of their object accepts (issue 25).

A harvest (``harvest_grasps``) keeps every grasp that holds on the true mesh. On a generated household
object (``generated+mug-0``, part labels per face) the functional judge can also tell which of them a task
would accept: mostly on the task's hold parts, nowhere on its free parts (``functional.judge``, the
benchmark's own rule). This command writes those that a task other than ``UNCONSTRAINED_TASKS`` accepts
as a dataset root of their own, so that training can list it beside the harvest: a grasp that keeps a
mug's rim free while holding its wall then appears twice, and the sampler proposes such grasps more often.
The sampler is not told the task; the task rule still chooses among its candidates.
"""
import argparse
from pathlib import Path

import numpy as np
import trimesh

from dexgrasp_affordance.tasks import load_task_table
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.objects import generated_face_labels, load_object

from .functional import afforded_tasks, DENSE_POINTS, judge, JUDGE_HAND_POINTS, LabelledObject, \
    posed_hands, PosedHands

# Tasks that accept any firm grasp say nothing about where to hold: a grasp they alone accept is not kept.
UNCONSTRAINED_TASKS = ('pick_up',)


def labelled_generated_object(name: str, seed: int = 0) -> LabelledObject:
    """Return a generated object as the judge knows it: dense surface samples with their part labels."""
    mesh = load_object(name).mesh
    labels = generated_face_labels(name)
    if len(labels) != len(mesh.faces):
        raise ValueError(f'{name}: {len(labels)} face labels for {len(mesh.faces)} faces')
    points, faces = trimesh.sample.sample_surface(mesh, DENSE_POINTS, seed=np.random.default_rng([seed, 25]))
    return LabelledObject(name, mesh, points.astype(np.float32), labels[faces].astype(np.int64),
                          mesh.face_normals[faces].astype(np.float32))


def functional_tasks(obj: LabelledObject, hands: PosedHands, tasks: dict) -> np.ndarray:
    """Return (K, T) bool: grasp k is a functional success for the object's afforded task t."""
    afforded = afforded_tasks(obj, tasks)
    valid = np.ones(len(hands.points), dtype=bool)     # the harvest kept only grasps that hold
    return np.array([[j.success for j in judge(obj, task, hands, valid)] for task in afforded]).T \
        if afforded else np.zeros((len(valid), 0), dtype=bool)


def select_functional(source: Path, out: Path, progress=None, tasks_kept=None) -> list:
    """Write the functional grasps of every generated-object shard of ``source`` under ``out``.

    ``tasks_kept``: the tasks whose acceptance keeps a grasp (default: every task but
    ``UNCONSTRAINED_TASKS``). Returns one summary row per shard: hand, object, grasps, functional grasps,
    and per afforded task the number it accepts.
    """
    from dexgrasp_dataset.dataset import read_index, rebuild_index, write_shard
    tasks = load_task_table()
    index = read_index(source)
    objects, models, rows = {}, {}, []
    for shard in index['shards']:
        if not shard['object'].startswith('generated+'):
            continue
        grasps = GraspSet.load(source / shard['file'])
        name = shard['object']
        obj = objects.setdefault(name, labelled_generated_object(name))
        model = models.setdefault(grasps.hand, HandModel(grasps.hand, n_surface_points=JUDGE_HAND_POINTS))
        accepted = functional_tasks(obj, posed_hands(model, grasps), tasks) if len(grasps) else \
            np.zeros((0, 0), dtype=bool)
        afforded = [task.name for task in afforded_tasks(obj, tasks)]
        constrained = np.array([name in tasks_kept if tasks_kept else name not in UNCONSTRAINED_TASKS
                                for name in afforded], dtype=bool)
        keep = accepted[:, constrained].any(axis=1) if accepted.size else np.zeros(len(grasps), dtype=bool)
        metadata = dict(shard, n_valid=int(keep.sum()), source_root=str(source),
                        selection='functional for an afforded task (select_functional_grasps)',
                        config=index['configs'][shard['config_tag']])
        write_shard(out, grasps.subset(keep), metadata)
        per_task = dict(zip(afforded, accepted.sum(axis=0).tolist())) if accepted.size else {}
        rows.append({'hand': grasps.hand, 'object': name, 'grasps': len(grasps),
                     'functional': int(keep.sum()), 'per_task': per_task})
        if progress:
            progress(rows[-1])
    rebuild_index(out)
    return rows


def summary_table(rows: list, tasks_kept=None) -> str:
    """Markdown: functional grasps per task over every shard (how often a harvested grasp fits a task)."""
    per_task = {}
    for row in rows:
        for task, count in row['per_task'].items():
            seen, accepted = per_task.get(task, (0, 0))
            per_task[task] = seen + row['grasps'], accepted + count
    lines = ['| task | harvested grasps on objects affording it | accepted | % |', '|---|---:|---:|---:|']
    for task, (seen, accepted) in sorted(per_task.items()):
        lines.append(f'| {task} | {seen} | {accepted} | {100 * accepted / max(seen, 1):.1f} |')
    total = sum(r['grasps'] for r in rows)
    kept = sum(r['functional'] for r in rows)
    kept_by = (f'one of {", ".join(tasks_kept)}' if tasks_kept
               else f'any task but {", ".join(UNCONSTRAINED_TASKS)}')
    lines.append(f'| **kept: {kept_by}** | {total} | {kept} | {100 * kept / max(total, 1):.1f} |')
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    """Select from the command line; write the root, its index and ``report.md``."""
    import sys
    from tqdm import tqdm
    parser = argparse.ArgumentParser(prog='select_functional_grasps', description=__doc__.split('\n')[0])
    parser.add_argument('--from', dest='source', type=Path, required=True, help='a harvest root')
    parser.add_argument('--out', type=Path, required=True, help='the root to write')
    parser.add_argument('--tasks', nargs='+', default=None,
                        help='keep the grasps these tasks accept (default: every task but '
                             f'{", ".join(UNCONSTRAINED_TASKS)})')
    args = parser.parse_args(argv)
    unknown = set(args.tasks or ()) - set(load_task_table())
    if unknown:
        parser.error(f'unknown tasks {sorted(unknown)}; known: {sorted(load_task_table())}')
    bar = tqdm(unit='shard')
    rows = select_functional(args.source, args.out, lambda row: bar.update(1), args.tasks)
    bar.close()
    table = summary_table(rows, args.tasks)
    (args.out / 'report.md').write_text(f'# select_functional_grasps {" ".join(argv or sys.argv[1:])}\n\n'
                                        f'{table}')
    print(table)
    return 0


if __name__ == '__main__':
    import sys
    sys.exit(main())
