"""The functional benchmark's judge, objects and summaries (no physics: the judge is pure geometry)."""
import numpy as np
import pytest

from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_affordance.tasks import load_task_table
from dexgrasp_selector.functional import (afforded_tasks, judge, Judgement, procedural_object, summarize,
                                          task_dependence)


@pytest.fixture(scope='module')
def mug():
    return procedural_object('mug', 0)


def _pad_over(obj, label, count=40, lift_m=0.003):
    """Return a hand stand-in: points hovering over one labelled part, along its normals."""
    index = np.flatnonzero(obj.labels == SEEN_LABELS.index(label))[:count]
    return obj.points[index] + lift_m * obj.normals[index]


def test_held_out_objects_carry_labels_normals_and_their_tasks(mug):
    assert mug.points.shape == mug.normals.shape and len(mug.labels) == len(mug.points)
    np.testing.assert_allclose(np.linalg.norm(mug.normals, axis=1), 1.0, atol=1e-4)
    tasks = {task.name for task in afforded_tasks(mug, load_task_table())}
    assert {'pour', 'drink', 'hand_over', 'hold_by_handle'} <= tasks and not {'cut', 'open', 'press'} & tasks
    turned = mug.rotated(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(turned.points[:, 0], -mug.points[:, 1], atol=1e-6)


def test_the_judge_wants_hold_contact_and_free_parts_untouched(mug):
    tasks = load_task_table()
    on_handle, on_rim = _pad_over(mug, 'grasp'), _pad_over(mug, 'pourable')
    pour = judge(mug, tasks['pour'], np.stack([on_handle, on_rim]), np.array([True, True]))
    assert pour[0].success and pour[0].hold_contacts > 0 and pour[0].free_contacts == 0
    assert not pour[1].success and pour[1].free_contacts > 0
    handed = judge(mug, tasks['hand_over'], on_handle[None], np.array([True]))[0]
    assert not handed.success and handed.free_contacts > 0       # the receiver's handle is taken
    assert not judge(mug, tasks['pour'], on_handle[None], np.array([False]))[0].success   # invalid
    # A finger on the outer wall does not touch the inner wall 4 mm behind it (aligned distance).
    on_wall = judge(mug, tasks['pour'], _pad_over(mug, 'wrap_grasp')[None], np.array([True]))[0]
    assert on_wall.success, on_wall


def test_summaries_average_hands_and_count_task_dependent_choices():
    row = lambda hand, task, ok, chosen: {  # noqa: E731
        'object': 'o', 'hand': hand, 'view': 'full', 'task': task, 'achievable': None,
        'success': {'task': ok, 'paper': False}, 'chosen': {'task': chosen, 'paper': 3},
        'validated': {'task': 8, 'paper': 8}}
    rows = [row('allegro', 'pour', True, 1), row('allegro', 'hand_over', False, 2),
            row('barrett', 'pour', True, 5), row('barrett', 'hand_over', True, 6)]
    table = summarize(rows, hands=('allegro', 'barrett'))
    assert table[('full', 'allegro')]['task'] == 50.0 and table[('full', 'mean')]['task'] == 75.0
    assert table[('full', 'mean')]['paper'] == 0.0
    dependence = task_dependence(rows, load_task_table())
    assert dependence[('full', 'task')] == (100.0, 2) and dependence[('full', 'paper')] == (0.0, 2)
    assert not Judgement(True, 10, 4, 0).success and Judgement(True, 10, 5, 0).success
