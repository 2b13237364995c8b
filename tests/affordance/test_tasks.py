"""Task semantics: the table, free text -> task through MiniLM, refusals, hold/free scores."""
import numpy as np
import pytest

from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_affordance.tasks import (group_scores, HELD_OUT_TEXTS, load_task_table, REFUSED_TEXTS,
                                       TaskError, TaskRefused, TaskResolver, TASKS_FILE)


@pytest.fixture(scope='module')
def resolver(segmenter):
    return segmenter.resolver()


def test_the_shipped_table_is_consistent():
    tasks = load_task_table()
    assert {'pour', 'cut', 'hand_over', 'open', 'drink', 'stab', 'press', 'hang', 'pick_up'} <= tasks.keys()
    pour = tasks['pour']
    assert set(pour.hold) == {'grasp', 'wrap_grasp'} and {'pourable', 'contain'} <= set(pour.free)
    assert tasks['hand_over'].free == ('grasp',) and 'grasp' not in tasks['hand_over'].hold
    for task in tasks.values():
        assert set(task.hold) <= set(SEEN_LABELS) and set(task.free) <= set(SEEN_LABELS)
    phrasings = {p.lower() for task in tasks.values() for p in task.phrasings}
    assert not phrasings & set(HELD_OUT_TEXTS), 'the held-out texts must stay out of the table'


@pytest.mark.parametrize('body, message', [
    ('[x]\nhold = ["grasp"]\nfree = []\n', "missing \\['phrasings'\\]"),
    ('[x]\nhold = ["handle"]\nfree = []\nphrasings = []\n', "unknown labels \\['handle'\\]"),
    ('[x]\nhold = ["grasp"]\nfree = ["grasp"]\nphrasings = []\n', 'both held and kept free'),
    ('[x]\nhold = []\nfree = []\nphrasings = []\n', 'at least one hold label'),
    ('[x]\nhold = ["grasp"]\nfree = []\nphrasings = ["pour"]\n[y]\nhold = ["grasp"]\nfree = []\n'
     'phrasings = ["Pour"]\n', "belongs to both 'x' and 'y'"),
])
def test_a_malformed_table_is_refused_with_the_reason(tmp_path, body, message):
    path = tmp_path / 'tasks.toml'
    path.write_text(body)
    with pytest.raises(TaskError, match=message):
        load_task_table(path)


def test_exact_names_and_phrasings_resolve_with_similarity_one(resolver):
    for text, task in [('pour', 'pour'), ('Hand it over', 'hand_over'), ('hold', 'pick_up'),
                       ('open the lid', 'open'), ('hold it by the handle', 'hold_by_handle')]:
        match = resolver.resolve(text)
        assert (match.task.name, match.similarity) == (task, 1.0), text


def test_everyday_texts_outside_the_table_reach_their_task(resolver):
    wrong = {text: resolver.resolve(text).task.name for text, want in HELD_OUT_TEXTS.items()
             if resolver.resolve(text).task.name != want}
    assert not wrong


@pytest.mark.parametrize('text', REFUSED_TEXTS + ('',))
def test_texts_that_name_no_task_are_refused_with_the_nearest(resolver, text):
    with pytest.raises(TaskRefused, match='matches no known task|empty') as refusal:
        resolver.resolve(text)
    if text:
        assert 'nearest' in str(refusal.value) and 'tasks: ' in str(refusal.value)


def test_a_bare_label_becomes_its_own_task(resolver):
    match = resolver.resolve('wrap grasp')
    assert match.task.is_label and match.task.hold == ('wrap_grasp',) and match.task.free == ()


def test_group_scores_are_the_best_label_of_each_group_over_the_winner():
    tasks = load_task_table(TASKS_FILE)
    probabilities = np.zeros((3, len(SEEN_LABELS)), dtype=np.float32)
    index = SEEN_LABELS.index
    probabilities[0, [index('grasp'), index('wrap_grasp'), index('contain')]] = [0.3, 0.2, 0.5]
    probabilities[1, [index('pourable'), index('contain'), index('grasp')]] = [0.3, 0.5, 0.2]
    probabilities[2, [index('none'), index('grasp')]] = [0.8, 0.2]
    hold, free = group_scores(probabilities, SEEN_LABELS, tasks['pour'])
    np.testing.assert_allclose(hold, [0.6, 0.4, 0.25])
    np.testing.assert_allclose(free, [1.0, 1.0, 0.0])
    hold, free = group_scores(probabilities, SEEN_LABELS, tasks['pick_up'])
    assert not free.any()


def test_segment_task_scores_the_hold_and_free_parts_of_a_knife(segmenter):
    from dexgrasp_affordance.data.dataset import procedural_object
    points, labels = procedural_object('knife', [0, 0, 1])
    result = segmenter.segment_task(points, 'cut the bread')
    assert result.task.task.name == 'cut' and result.label_match.best_label == 'cut'
    assert result.hold.shape == result.free.shape == result.scores.shape == (len(points),)
    handle = labels == SEEN_LABELS.index('grasp')
    blade = np.isin(labels, [SEEN_LABELS.index('cut'), SEEN_LABELS.index('stab')])
    assert result.hold_region[handle].mean() > 0.5 > result.hold_region[blade].mean()
    assert result.free_region[blade].mean() > 0.5 > result.free_region[handle].mean()
    assert not (result.hold_region & result.free_region).any()
    with pytest.raises(TaskRefused):
        segmenter.segment_task(points, 'asdf qwerty')


def test_resolver_works_on_any_encoder():
    class Words:  # bag-of-letters stand-in: proves the resolver only needs encode()
        def encode(self, texts):
            vectors = np.array([[t.count(c) for c in 'abcdefghijklmnopqrstuvwxyz '] for t in texts], float)
            return vectors / np.maximum(np.linalg.norm(vectors, axis=1, keepdims=True), 1e-9)
    resolver = TaskResolver(Words(), min_task_similarity=0.99, min_label_similarity=0.99)
    assert resolver.resolve('pour').task.name == 'pour'
    with pytest.raises(TaskRefused):
        resolver.resolve('zzz')
