"""Trial (issue 25): count the grasps sampled for a hold region that pass the functional judge.

On held-out objects with their true parts (no selector, no segmentation), for "pour" and "hold by the
handle" and three hands, N grasps per source, each source seeded alike:

* ``whole``: the shipped sampler on the whole cloud;
* ``part_alone``: the shipped sampler on the hold part's points alone (what hold sampling does today);
* ``cond:W``: a hold-mask checkpoint (``train_sampler --hold-mask``) on the whole cloud with the part as
  its hold region, classifier-free guidance weight W (1: none).

Every grasp is validated on the true mesh and judged as ``evaluate_functional`` judges a chosen grasp.
Prints per case and the totals: geometric passes (the judge with physics ignored), valid, and both.

    python scripts/hold_mask_trial.py --checkpoint CKPT --sources whole part_alone cond:6
"""
import argparse
import json

import numpy as np
from scipy.spatial import cKDTree

from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_affordance.tasks import load_task_table
from dexgrasp_sampler.sampler import GraspSampler
from dexgrasp_selector.functional import (_Verdicts, FunctionalBenchmark, judge, pipeline_cloud,
                                          procedural_object, random_rotation, real_object)

TASKS = ('pour', 'hold_by_handle')
HANDS = ('allegro', 'shadowhand', 'barrett')


def trial_objects() -> list:
    """Return the YCB mug and the first held-out procedural teapot, mug, pan and kettle, turned at random."""
    objects = [real_object('ycb+025_mug')] + [procedural_object(family, 0)
                                              for family in ('teapot', 'mug', 'pan', 'kettle')]
    return [obj.rotated(random_rotation(100 + k)) for k, obj in enumerate(objects)]


def sample(source: str, bench, conditioned, cloud, mask, hand: str, n: int):
    """Return the N grasps of one source."""
    if source == 'whole':
        return bench.sampler.sample(cloud, hand, n, seed=1).grasps
    if source == 'part_alone':
        return bench.sampler.sample(cloud[mask], hand, n, seed=1).grasps
    weight = float(source.split(':')[1])
    return conditioned.sample(cloud, hand, n, seed=1, hold=mask, hold_weight=weight).grasps


def main() -> None:
    """Run the trial and print one JSON line per case, then the totals."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--checkpoint', help='a hold-mask checkpoint (for cond:W sources)')
    parser.add_argument('--sources', nargs='+', default=['whole', 'part_alone'])
    parser.add_argument('--grasps', type=int, default=32)
    args = parser.parse_args()
    bench = FunctionalBenchmark(hold_sampling=0.0)
    conditioned = GraspSampler(args.checkpoint) if args.checkpoint else None
    tasks = load_task_table()
    totals = {source: np.zeros(3, dtype=int) for source in args.sources}
    for k, obj in enumerate(trial_objects()):
        cloud, _ = pipeline_cloud(obj, 'full', np.random.default_rng(k))
        truth = obj.labels[cKDTree(obj.points).query(cloud)[1]]
        for task in (tasks[name] for name in TASKS):
            hold = np.isin(truth, [SEEN_LABELS.index(label) for label in task.hold])
            free = np.isin(truth, [SEEN_LABELS.index(label) for label in task.free])
            mask = hold & ~free
            if hold.sum() < 32:
                continue
            for hand in HANDS:
                row = {'object': obj.name, 'task': task.name, 'hand': hand}
                for source in args.sources:
                    grasps = sample(source, bench, conditioned, cloud, mask, hand, args.grasps)
                    geometric = judge(obj, task, bench.posed(hand, grasps, 2048), np.ones(len(grasps), bool))
                    verdicts = _Verdicts(bench, obj, cloud, grasps)
                    verdicts.ensure(np.arange(len(grasps)))
                    final = judge(obj, task, verdicts.judged_of(np.arange(len(grasps))), verdicts.true_valid)
                    counts = np.array([sum(j.success for j in geometric), int(verdicts.true_valid.sum()),
                                       sum(j.success for j in final)])
                    totals[source] += counts
                    row[source] = dict(zip(('geometric', 'valid', 'success'), counts.tolist()))
                print(json.dumps(row), flush=True)
    print('totals (geometric, valid, success):', {s: t.tolist() for s, t in totals.items()})
    bench.close()


if __name__ == '__main__':
    main()
