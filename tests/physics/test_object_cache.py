"""The prepared-object cache: a second validation on the same cloud reconstructs and decomposes nothing.

Issue 27 (a second plan on the same object pays nothing) and issue 29 (the same verdicts on a cold and a
warm cache): the warm answer is the cold one, in memory and from the decomposition's disk cache.
"""
import numpy as np
import pytest

from dexgrasp_hands.objects import sample_object_cloud
from dexgrasp_physics.params import PhysicsParams
from dexgrasp_physics.synthetic import closing_grasps
from dexgrasp_physics.validator import ObjectCache, PhysicsValidator


@pytest.fixture(scope='module')
def cylinder_cloud(cylinder):
    return sample_object_cloud(cylinder, 1024, 0).points.astype(np.float64)


@pytest.fixture(scope='module')
def cold_run(tmp_path_factory, cylinder_cloud):
    # A validator with an empty disk cache: the first preparation reconstructs and runs CoACD.
    cache_dir = tmp_path_factory.mktemp('cold_cache')
    judge = PhysicsValidator(PhysicsParams(), workers=1, cache_dir=cache_dir)
    target = judge.prepare_object(cloud=cylinder_cloud)
    grasps = closing_grasps(judge.hand_model('ezgripper'), target.geometry, 6, seed=3)
    verdicts, _ = judge.validate(grasps, target)
    yield judge, cache_dir, grasps, target, verdicts
    judge.close()


def _assert_same_verdicts(result, reference):
    np.testing.assert_array_equal(result.extras['valid'], reference.extras['valid'])
    np.testing.assert_array_equal(result.extras['failure_reason'], reference.extras['failure_reason'])
    np.testing.assert_array_equal(result.translation, reference.translation)
    np.testing.assert_array_equal(result.theta, reference.theta)
    np.testing.assert_array_equal(result.extras['displacement_m'], reference.extras['displacement_m'])


def test_a_second_validation_on_the_same_cloud_hits_the_cache_and_gives_the_same_verdicts(
        cold_run, cylinder_cloud):
    judge, _, grasps, cold_target, cold_verdicts = cold_run
    assert (judge.objects.hits, judge.objects.misses) == (0, 1)
    warm_target = judge.prepare_object(cloud=cylinder_cloud.copy())        # same content, another array
    assert (judge.objects.hits, judge.objects.misses) == (1, 1)
    assert warm_target is cold_target
    warm_verdicts, _ = judge.validate(grasps, warm_target)
    _assert_same_verdicts(warm_verdicts, cold_verdicts)


def test_a_new_process_on_a_warm_disk_cache_gives_the_same_pieces_and_verdicts(cold_run, cylinder_cloud):
    _, cache_dir, grasps, cold_target, cold_verdicts = cold_run
    fresh = PhysicsValidator(PhysicsParams(), workers=1, cache_dir=cache_dir)
    try:
        target = fresh.prepare_object(cloud=cylinder_cloud)
        assert target.pieces.mesh_hash == cold_target.pieces.mesh_hash
        for warm, cold in zip(target.pieces.vertices, cold_target.pieces.vertices):
            np.testing.assert_array_equal(warm, cold)
        verdicts, _ = fresh.validate(grasps, target)
        _assert_same_verdicts(verdicts, cold_verdicts)
    finally:
        fresh.close()


def test_another_collision_model_or_viewpoint_is_another_entry(cold_run, cylinder_cloud):
    judge = cold_run[0]
    before = judge.objects.misses
    hull = judge.prepare_object(cloud=cylinder_cloud, collision_model='convex-hull')
    assert judge.objects.misses == before + 1 and hull.reconstruction.startswith('convex-hull')
    assert judge.prepare_object(cloud=cylinder_cloud, collision_model='convex-hull') is hull
    judge.prepare_object(cloud=cylinder_cloud, collision_model='convex-hull', viewpoint=(0.0, 0.0, -0.5))
    assert judge.objects.misses == before + 2


def test_the_cache_keeps_the_most_recently_used_entries_up_to_its_size():
    cache = ObjectCache(size=2)
    made = []

    def make(key):
        return lambda: made.append(key) or key

    for key in ('a', 'b', 'a', 'c', 'a', 'b'):       # 'c' drops 'b' (least recent), then 'b' drops 'c'
        assert cache.get(key, make(key)) == key
    assert made == ['a', 'b', 'c', 'b'] and len(cache) == 2
    assert (cache.hits, cache.misses) == (2, 4)
    cache.resize(0)
    assert len(cache) == 0 and cache.get('a', make('a')) == 'a' and len(cache) == 0
