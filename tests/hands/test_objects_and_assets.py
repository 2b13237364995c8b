"""Objects by name, cleaning, clouds; the assets folder and its error message."""
import numpy as np
import pytest

from mesh_distance import mesh_distance

from dexgrasp_hands import assets
from dexgrasp_hands.objects import evaluation_only, load_object, multidex_split, named_objects, \
    sample_object_cloud, UnknownObject, WIDE_HELD_OUT, wide_split


def test_split_has_48_train_and_10_test_objects():
    split = multidex_split()
    assert len(split['train']) == 48 and len(split['test']) == 10
    assert not set(split['train']) & set(split['test'])


def test_the_wide_split_keeps_every_evaluation_object_out_of_training():
    """Issue 30: the wide training set adds every other installed object, never a test or held-out one."""
    split, wide = multidex_split(), wide_split()
    assert wide['train'][:48] == split['train'] and wide['holdout'] == list(WIDE_HELD_OUT)
    assert len(wide['train']) > 80 and len(set(wide['train'])) == len(wide['train'])
    assert not set(wide['train']) & (set(split['test']) | set(WIDE_HELD_OUT))
    assert not any(name.endswith('cups') for name in wide['train'])       # the held-out cup's other sizes
    assert evaluation_only(wide['train']) == [] and evaluation_only(['ycb+mug', 'contactdb+apple']) \
        == ['ycb+mug', 'contactdb+apple']
    for name in WIDE_HELD_OUT + ('ycb+072-b_toy_airplane',):
        assert len(load_object(name).mesh.faces) > 100


def test_named_object_sets_expand_in_order_without_duplicates():
    assert named_objects(['test']) == multidex_split()['test']
    assert named_objects(['ycb+mug', 'wide-holdout'])[:2] == ['ycb+mug', 'contactdb+mug']
    assert len(named_objects(['wide-holdout', 'ycb+mug'])) == len(WIDE_HELD_OUT)
    assert load_object('ycb+065-j_cups').source_path.name == '065-j_cups.stl'     # one part of a set
    assert load_object('ycb+cups').source_path.name == '065-a_cups.stl'


@pytest.mark.parametrize('name', ['contactdb+mug', 'contactdb+door_knob', 'ycb+baseball', 'ycb+toy_airplane'])
def test_objects_load_centred_in_metres(name):
    model = load_object(name)
    assert np.allclose(model.mesh.bounds.mean(axis=0), 0, atol=1e-9)
    assert 0.02 < model.mesh.extents.max() < 0.4


def test_ycb_slivers_are_removed_and_multi_part_objects_kept():
    assert load_object('ycb+pear').removed_components > 0 and load_object('ycb+pear').watertight
    door_knob = load_object('contactdb+door_knob')
    assert door_knob.removed_components == 0 and len(door_knob.mesh.faces) > 10000


def test_cloud_is_deterministic_and_on_the_surface():
    mesh = load_object('contactdb+apple').mesh
    first, second = sample_object_cloud(mesh, 512, seed=3), sample_object_cloud(mesh, 512, seed=3)
    assert np.array_equal(first.points, second.points)
    assert first.points.shape == (512, 3)
    assert mesh_distance(mesh, first.points).max() < 1e-5
    outward = (first.normals * first.points).sum(axis=1) > 0   # an apple is star-shaped about its centre
    assert outward.mean() > 0.95


def test_unknown_objects_are_named():
    with pytest.raises(UnknownObject, match='dataset must be'):
        load_object('shapenet+mug')
    with pytest.raises(UnknownObject, match='must look like'):
        load_object('mug')
    with pytest.raises(UnknownObject, match='missing asset'):
        load_object('contactdb+teapot')


def test_missing_assets_name_the_variable(monkeypatch, tmp_path):
    monkeypatch.setenv(assets.ASSETS_ENV, str(tmp_path / 'nowhere'))
    with pytest.raises(assets.AssetsNotFound, match='DEXGRASP_ASSETS'):
        assets.assets_root()


def test_the_unseen_side_of_a_round_object_mirrors_its_seen_side():
    import trimesh
    from dexgrasp_hands.objects import estimate_normals, mirrored_unseen_side, view_depth
    sphere = sample_object_cloud(trimesh.creation.icosphere(subdivisions=3, radius=0.05), 2048, seed=0)
    camera = np.array([0.0, 0.5, 0.0])
    seen = sphere.points[sphere.points[:, 1] > 0.002]          # what a camera on +y sees: the near half
    normals = estimate_normals(seen, viewpoint=camera)
    assert view_depth(seen, camera).middle == pytest.approx(0.5, abs=0.005)    # the sphere's centre
    back, back_normals, source = mirrored_unseen_side(seen, normals, camera, gap_m=0.01)
    assert len(back) > 0.7 * len(seen) and np.all(source < len(seen))
    radius = np.linalg.norm(back, axis=1)
    assert np.all(np.abs(radius - 0.05) < 0.004)                # on the sphere, on the far side
    assert np.all(back[:, 1] < 0.0) and np.all(back_normals[:, 1] <= 0.05)    # facing away from the camera
    assert np.allclose(back[:, [0, 2]], seen[source][:, [0, 2]], atol=1e-3)   # moved along the view only
    with pytest.raises(ValueError, match='centre'):
        view_depth(seen, seen.mean(axis=0))
