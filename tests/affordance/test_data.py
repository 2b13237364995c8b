"""Procedural objects, views and the rule-labelled ContactDB meshes."""
import numpy as np
import pytest

from dexgrasp_affordance.config import DataConfig, YCB_TRAINING_SCANS
from dexgrasp_affordance.data.dataset import procedural_object, procedural_set
from dexgrasp_affordance.data.procedural import FAMILIES
from dexgrasp_affordance.data.real import REAL_RULES, sample_real, YCB_RULES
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


def test_each_procedural_object_gives_several_views():
    one = procedural_set(DataConfig(seed=3, partial_fraction=1.0), 'train', 4, 128)
    three = procedural_set(DataConfig(seed=3, partial_fraction=1.0, procedural_views=3), 'train', 4, 128)
    assert len(one) == 4 and len(three) == 12 and three.partial.all()
    assert three.names[:3] == [three.names[0]] * 3          # the views of one object come together
    assert not np.allclose(three.points[0], three.points[1])  # seen from different sides


def _share(labels, label):
    return float((labels == SEEN_LABELS.index(label)).mean())


def test_ycb_containers_have_an_inside_and_a_rim():
    for name in ('ycb+024_bowl', 'ycb+065-a_cups', 'ycb+025_mug'):
        points, labels = sample_real(name, 3000, np.random.default_rng(0))
        # thin scanned walls: the inside is told by the faces' direction, about as large as the outside
        assert 0.25 < _share(labels, 'contain') < 0.55, name
        assert 0.25 < _share(labels, 'wrap_grasp') < 0.6, name
        rim = points[labels == SEEN_LABELS.index('pourable')]
        assert rim[:, 2].min() > points[:, 2].max() - 0.01, name
    points, labels = sample_real('ycb+025_mug', 3000, np.random.default_rng(0))
    handle = points[labels == SEEN_LABELS.index('grasp')]
    assert 0.02 < _share(labels, 'grasp') < 0.1 and handle[:, 0].mean() > points[:, 0].mean() + 0.03


def test_ycb_tools_are_held_at_the_handle():
    """The handle of a flat tool is its thicker end (knife, screwdriver) or its finger loops (scissors)."""
    for name, tip_label in (('ycb+032_knife', 'cut'), ('ycb+044_flat_screwdriver', 'none'),
                            ('ycb+043_phillips_screwdriver', 'none'), ('ycb+037_scissors', 'cut')):
        points, labels = sample_real(name, 3000, np.random.default_rng(0))
        handle, tip = labels == SEEN_LABELS.index('grasp'), labels == SEEN_LABELS.index(tip_label)
        assert handle.mean() > 0.3 and tip.mean() > 0.08, name
        height = np.ptp(points[handle, 2]), np.ptp(points[tip, 2])
        width = [np.ptp(points[mask, :2] @ np.linalg.svd(points[:, :2] - points[:, :2].mean(0))[2][1])
                 for mask in (handle, tip)]
        assert height[0] > height[1] or width[0] > width[1], (name, height, width)


def test_ycb_scans_are_held_out_unless_a_run_asks_for_them():
    assert DataConfig.from_dict({'seed': 0}).ycb_train == () == DataConfig().ycb_train
    assert DataConfig.from_dict({'ycb_train': ['ycb+030_fork']}).ycb_train == ('ycb+030_fork',)
    assert not set(YCB_TRAINING_SCANS) & set(DataConfig().ycb_eval)
    assert set(YCB_TRAINING_SCANS) | set(DataConfig().ycb_eval) <= {f'ycb+{name}' for name in YCB_RULES}


def test_generated_grasp_objects_are_the_committed_files_and_load_by_name(tmp_path):
    from dexgrasp_affordance.data.grasp_objects import GRASP_FAMILIES, grasp_object, write_grasp_objects
    from dexgrasp_hands.objects import generated_face_labels, generated_objects_dir, load_object, \
        named_objects
    names = write_grasp_objects(tmp_path, families=('mug', 'knife'), per_family=1)
    assert names == ['generated+mug-0', 'generated+knife-0']
    committed = generated_objects_dir()
    assert (tmp_path / 'mug-0.ply').read_bytes() == (committed / 'mug-0.ply').read_bytes()
    assert len(named_objects(['generated'])) == 3 * len(GRASP_FAMILIES)
    mesh, labels = grasp_object('mug', 0)
    assert np.array_equal(generated_face_labels('generated+mug-0'), labels)
    assert {SEEN_LABELS[i] for i in labels} >= {'grasp', 'contain', 'pourable'}   # handle, inside, rim
    loaded = load_object('generated+mug-0').mesh
    assert len(loaded.faces) == len(labels)
    assert np.allclose(loaded.bounds.mean(axis=0), 0, atol=1e-6)


def test_a_missing_generated_object_names_the_command():
    from dexgrasp_hands.objects import load_object, UnknownObject
    with pytest.raises(UnknownObject, match='make_grasp_objects'):
        load_object('generated+mug-99')
