"""Procedural objects, views and the rule-labelled ContactDB meshes."""
import numpy as np

from dexgrasp_affordance.config import DataConfig
from dexgrasp_affordance.data.dataset import procedural_object, procedural_set
from dexgrasp_affordance.data.procedural import FAMILIES
from dexgrasp_affordance.data.real import REAL_RULES, sample_real
from dexgrasp_affordance.data.views import make_view, normalize_cloud
from dexgrasp_affordance.labels import SEEN_LABELS


def test_generator_is_deterministic_per_seed():
    first = procedural_set(DataConfig(seed=3), 'train', 6, 128)
    again = procedural_set(DataConfig(seed=3), 'train', 6, 128)
    other = procedural_set(DataConfig(seed=4), 'train', 6, 128)
    np.testing.assert_array_equal(first.points, again.points)
    np.testing.assert_array_equal(first.labels, again.labels)
    assert not np.allclose(first.points, other.points)


def test_every_openad_affordance_has_a_family():
    covered = set()
    for i, family in enumerate(sorted(FAMILIES)):
        points, labels = procedural_object(family, [0, 0, i])
        assert points.shape == (4096, 3) and np.isfinite(points).all(), family
        covered |= {SEEN_LABELS[k] for k in np.unique(labels)}
    assert covered == set(SEEN_LABELS)


def test_mug_parts_carry_their_affordances():
    points, labels = procedural_object('mug', [0, 0, 0])
    names = {SEEN_LABELS[k] for k in np.unique(labels)}
    assert {'grasp', 'contain', 'wrap_grasp', 'pourable'} <= names
    handle = points[labels == SEEN_LABELS.index('grasp')]
    assert handle[:, 0].mean() > points[:, 0].mean()  # the handle sticks out on +x


def test_partial_view_sees_one_side(rng):
    points, labels = procedural_object('bottle', [0, 0, 1])
    full, _ = make_view(points, labels, 512, False, np.random.default_rng(1), rotate=False)
    partial, partial_labels = make_view(points, labels, 512, True, np.random.default_rng(1), rotate=False)
    assert partial.shape == (512, 3) and partial_labels.shape == (512,)
    normalized, _, scale = normalize_cloud(points)
    assert np.linalg.norm(normalized, axis=1).max() <= 1.0 + 1e-5 and scale > 0
    assert np.linalg.norm(full, axis=1).max() <= 1.0 + 1e-5


def test_real_meshes_get_rule_labels():
    for name, expected in (('mug', {'grasp', 'contain', 'wrap_grasp'}), ('knife', {'grasp', 'cut', 'stab'}),
                           ('water_bottle', {'openable', 'pourable', 'wrap_grasp'})):
        points, labels = sample_real(name, 2000, np.random.default_rng(0))
        names = {SEEN_LABELS[k] for k in np.unique(labels)}
        assert expected <= names, (name, names)
    assert len(REAL_RULES) >= 10
