"""select_functional_grasps (issue 25): harvested grasps that a task with a place to hold would accept."""
from pathlib import Path

import numpy as np

from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_affordance.tasks import load_task_table
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_selector.functional import afforded_tasks, JUDGE_HAND_POINTS
from dexgrasp_selector.functional_harvest import functional_tasks, labelled_generated_object, posed_hands, \
    select_functional, UNCONSTRAINED_TASKS

HARVEST = Path('src/dexgrasp_dataset/harvest/generated')
SHARD = 'allegro/generated+mug-0__seed0.npz'


def test_a_generated_object_is_labelled_as_its_parts():
    mug = labelled_generated_object('generated+mug-0')
    names = {SEEN_LABELS[i] for i in np.unique(mug.labels)}
    assert {'grasp', 'contain', 'pourable', 'wrap_grasp'} <= names
    assert {task.name for task in afforded_tasks(mug, load_task_table())} >= {'pour', 'hang', 'pick_up'}


def _one_shard_root(root: Path) -> GraspSet:
    """Copy the harvest's Allegro shard of generated+mug-0 into a root of its own; return its grasps."""
    from dexgrasp_dataset.dataset import read_index, rebuild_index, write_shard
    index = read_index(HARVEST)
    shard = next(s for s in index['shards'] if s['file'] == SHARD)
    grasps = GraspSet.load(HARVEST / SHARD)
    write_shard(root, grasps, dict(shard, config=index['configs'][shard['config_tag']]))
    rebuild_index(root)
    return grasps


def test_only_grasps_a_constrained_task_accepts_are_written(tmp_path):
    from dexgrasp_dataset.dataset import load_dataset
    grasps = _one_shard_root(tmp_path / 'harvest')

    rows = select_functional(tmp_path / 'harvest', tmp_path / 'functional')

    mug = labelled_generated_object('generated+mug-0')
    tasks = load_task_table()
    accepted = functional_tasks(mug, posed_hands(HandModel('allegro', n_surface_points=JUDGE_HAND_POINTS),
                                                 grasps), tasks)
    names = [task.name for task in afforded_tasks(mug, tasks)]
    constrained = [name not in UNCONSTRAINED_TASKS for name in names]
    expected = int(accepted[:, constrained].any(axis=1).sum())
    assert rows[0]['functional'] == expected and rows[0]['grasps'] == len(grasps)
    assert rows[0]['per_task'] == dict(zip(names, accepted.sum(axis=0).tolist()))
    kept = load_dataset(tmp_path / 'functional', max_penetration_m=None, distinct=False)
    assert len(kept.h) == expected


def test_the_kept_tasks_can_be_named(tmp_path):
    _one_shard_root(tmp_path / 'harvest')
    rows = select_functional(tmp_path / 'harvest', tmp_path / 'pour', tasks_kept=['pour'])
    assert rows[0]['functional'] == rows[0]['per_task']['pour']
