"""evaluate_sampler's pairs as Dask jobs: two local workers give the serial run's results, in its order."""
import numpy as np

from dexgrasp_physics import validate_grasp_set

from dexgrasp_sampler.evaluation import _sample_function, _samplers_by_hand, evaluate, evaluate_on_dask, \
    SamplerSetup
from dexgrasp_sampler.guidance import UNGUIDED

from conftest import HANDS, OBJECT

N_PER_PAIR = 4
STEPS = 5
POINTS = 2048          # as evaluate_sampler samples the object clouds


def test_two_dask_workers_give_the_serial_results_pair_by_pair(trained):
    checkpoint = str(trained['final'].resolve())
    objects = [OBJECT]
    sample = _sample_function(_samplers_by_hand([checkpoint]), 'ddim', STEPS, POINTS, UNGUIDED)
    serial = evaluate(sample, validate_grasp_set, HANDS, objects, N_PER_PAIR, seed=3)
    setup = SamplerSetup((checkpoint,), 'ddim', STEPS, POINTS, UNGUIDED)
    seen = []
    on_dask, timings = evaluate_on_dask(setup, HANDS, objects, N_PER_PAIR, 3,
                                        progress=lambda hand, name, result: seen.append((hand, name)),
                                        workers=2)
    pairs = [(hand, name) for hand in HANDS for name in objects]
    assert [(r.hand, r.object_name) for r in on_dask] == pairs == [(r.hand, r.object_name) for r in serial]
    assert sorted(seen) == sorted(pairs) and len(timings) == len(pairs)
    for ours, theirs in zip(on_dask, serial):
        np.testing.assert_array_equal(ours.valid, theirs.valid)
        np.testing.assert_array_equal(ours.theta, theirs.theta)
        np.testing.assert_array_equal(ours.penetration_m, theirs.penetration_m)
