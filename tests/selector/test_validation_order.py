"""Best-first and 'all' validation through the real Planner, the three peers replaced by in-process fakes.

Issue 27: when the best-ranked candidate is valid, both orders choose the same grasp; best-first validates
only its first batch to find it. The fakes answer at once: the sampler returns fixed grasps closed around a
sphere, the affordance node a map (hold: the upper half), physics a verdict per grasp id.
"""
from concurrent.futures import Future
import copy

import numpy as np
import pytest
import trimesh
from dexgrasp_msgs.msg import AffordanceMap
from dexgrasp_msgs.srv import SampleGrasps, SegmentAffordance, ValidateGrasps
from std_msgs.msg import Header

from dexgrasp_hands.cloud_msgs import cloud_to_xyz, xyz_to_cloud
from dexgrasp_hands.grasp_msgs import grasp_set_to_msg
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.objects import sample_object_cloud
from dexgrasp_physics.object_geometry import ObjectGeometry
from dexgrasp_physics.synthetic import closing_grasps
from dexgrasp_selector.planner import Planner, PlanSettings

HAND = 'ezgripper'
CANDIDATES = 16
BATCH = 4


class _FakeClient:
    """A service client whose answers come from ``answer(request)`` at once (an empty request is refused)."""

    def __init__(self, name, response_type, answer):
        self.srv_name = name
        self._response_type = response_type
        self._answer = answer
        self.requests = []

    def service_is_ready(self):
        return True

    def wait_for_service(self, timeout_sec=None):
        return True

    def call_async(self, request):
        future = Future()
        empty = request == type(request)()
        refusal = self._response_type(success=False, message='empty request')
        future.set_result(refusal if empty else self._answer(request))
        if not empty:
            self.requests.append(request)
        return future

    def remove_pending_request(self, future):
        pass


class _Logger:
    def info(self, text):
        pass

    warning = warn = error = info


@pytest.fixture(scope='module')
def scene():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    points = sample_object_cloud(sphere, 1024, seed=0).points.astype(np.float32)
    model = HandModel(HAND, n_surface_points=512)
    grasps = closing_grasps(model, ObjectGeometry(sphere), CANDIDATES, seed=0)
    header = Header(frame_id='object')
    sampled = grasp_set_to_msg(grasps, model.joint_names, header, 'plan-1', hand_model=model)
    hold = (points[:, 2] > 0.0).astype(np.float32)
    free = np.zeros(len(points), dtype=np.float32)
    affordance_map = AffordanceMap(header=header, label='hold it', threshold=0.5, task_threshold=0.99,
                                   task='hold', hold_labels=['grasp'],
                                   cloud=xyz_to_cloud(points, header,
                                                      {'score': hold, 'hold': hold, 'free': free}))
    return points, header, sampled, affordance_map


def _plan(scene, validation: str, valid_ids, k: int = 1, recheck: bool = False, look_past: int = 0):
    points, header, sampled, affordance_map = scene

    def validate(request):
        grasps = request.grasps
        for grasp in grasps.grasps:
            grasp.quality.physics_checked = True
            grasp.quality.physics_valid = grasp.id in valid_ids
        return ValidateGrasps.Response(success=True, grasps=grasps,
                                       num_valid=sum(g.quality.physics_valid for g in grasps.grasps))

    clients = {
        'sample': _FakeClient('/sample_grasps', SampleGrasps.Response,
                              lambda request: SampleGrasps.Response(success=True, grasps=sampled)),
        'segment': _FakeClient('/segment_affordance', SegmentAffordance.Response,
                               lambda request: SegmentAffordance.Response(success=True, map=affordance_map)),
        'validate': _FakeClient('/validate_grasps', ValidateGrasps.Response, validate),
    }
    settings = PlanSettings(validation=validation, validate_batch=BATCH, best_first_k=k,
                            recheck_refined=recheck, recheck_look_past=look_past)
    planner = Planner(clients, settings, _Logger())
    result = planner.plan('plan-1', xyz_to_cloud(points, header), None, 'hold it', HAND, CANDIDATES, 0)
    validated = [grasp.id for request in clients['validate'].requests for grasp in request.grasps.grasps]
    return result, validated


def _ranking(scene) -> list:
    """Return the grasp ids in the selection rule's order: best-first validates them all in that order."""
    every_id = {grasp.id for grasp in scene[2].grasps}
    return _plan(scene, 'best_first', every_id, k=len(every_id))[1]


def test_best_first_and_all_choose_the_same_grasp_when_the_best_ranked_one_is_valid(scene):
    every_id = {grasp.id for grasp in scene[2].grasps}
    ranked = _ranking(scene)
    assert sorted(ranked) == sorted(every_id)
    top = ranked[0]
    valid = {top} | set(sorted(every_id - {top})[::3])  # the top one and a third of the others
    best_first, validated_first = _plan(scene, 'best_first', valid)
    everything, validated_all = _plan(scene, 'all', valid)
    assert best_first.best.id == everything.best.id == top
    assert validated_first == ranked[:BATCH]             # stopped after the first batch
    assert sorted(validated_all) == sorted(every_id)     # 'all' validated every candidate
    assert len(everything.candidates.grasps) == len(valid)


def test_best_first_goes_past_an_invalid_top_to_the_best_valid_one(scene):
    ranked = _ranking(scene)
    valid = set(ranked[BATCH + 1:])                      # the whole first batch fails physics
    best_first, validated = _plan(scene, 'best_first', valid)
    everything, _ = _plan(scene, 'all', valid)
    assert validated == ranked[:2 * BATCH]
    assert best_first.best.id == everything.best.id == ranked[BATCH + 1]


def test_the_refined_check_puts_grasps_that_keep_the_task_first_and_can_look_further(scene):
    """recheck_refined: valid grasps whose (refined) hand holds mostly the hold part go first."""
    points, header, sampled, affordance_map = scene
    every_id = {grasp.id for grasp in sampled.grasps}
    ranked = _ranking(scene)
    planner = Planner({}, PlanSettings(), _Logger())
    by_id = {grasp.id: grasp for grasp in sampled.grasps}
    keeps = planner._keeps_task(HAND, points, [by_id[i] for i in ranked], header, affordance_map)
    assert 0 < keeps.sum() < len(ranked), keeps            # the fixture has grasps of both kinds
    result, validated = _plan(scene, 'all', every_id, recheck=True)
    assert keeps[ranked.index(result.best.id)]
    assert 'still hold mostly the hold parts' in result.message
    # One valid grasp in the first batch that does not keep the task, one further on that does: best-first
    # stops at the first batch by default, and finds the second when it may look past it.
    loose = next(i for i in range(BATCH) if not keeps[i])
    keeping = next(i for i in range(BATCH, len(ranked)) if keeps[i])
    valid = {ranked[loose], ranked[keeping]}
    first, stopped = _plan(scene, 'best_first', valid, recheck=True)
    assert stopped == ranked[:BATCH] and first.best.id == ranked[loose]
    assert 'none: the best compromise' in first.message
    further, looked = _plan(scene, 'best_first', valid, recheck=True, look_past=CANDIDATES)
    assert further.best.id == ranked[keeping] and looked == ranked[:(keeping // BATCH + 1) * BATCH]


def test_a_plan_estimates_the_normals_of_its_cloud_once(scene, monkeypatch):
    import dexgrasp_hands.objects as objects
    calls = []
    estimate = objects.estimate_normals
    monkeypatch.setattr(objects, 'estimate_normals',
                        lambda points, **options: calls.append(1) or estimate(points, **options))
    every_id = {grasp.id for grasp in scene[2].grasps}
    first, _ = _plan(scene, 'best_first', every_id)     # ranks all candidates, then chooses among the valid
    assert len(calls) == 1
    monkeypatch.setattr(objects, 'estimate_normals', estimate)
    second, _ = _plan(scene, 'best_first', every_id)    # a new planner: estimated again, the same choice
    assert second.best.id == first.best.id


def test_a_small_hold_part_gets_a_share_of_candidates_sampled_on_it_alone(scene):
    points, header, sampled, _ = scene
    cap = (points[:, 2] > 0.03).astype(np.float32)          # a handle-sized part: about a fifth of the cloud
    affordance_map = AffordanceMap(header=header, label='hold it by the handle', threshold=0.5,
                                   task_threshold=0.99, task='hold_by_handle', hold_labels=['grasp'],
                                   cloud=xyz_to_cloud(points, header, {'score': cap, 'hold': cap,
                                                                       'free': np.zeros_like(cap)}))

    def sample(request):
        grasps = copy.deepcopy(sampled)
        grasps.grasps = grasps.grasps[:request.num_grasps]
        return SampleGrasps.Response(success=True, grasps=grasps)

    def validate(request):
        for grasp in request.grasps.grasps:
            grasp.quality.physics_checked = grasp.quality.physics_valid = True
        return ValidateGrasps.Response(success=True, grasps=request.grasps,
                                       num_valid=len(request.grasps.grasps))

    def plan(share):
        clients = {'sample': _FakeClient('/sample_grasps', SampleGrasps.Response, sample),
                   'segment': _FakeClient('/segment_affordance', SegmentAffordance.Response,
                                          lambda request: SegmentAffordance.Response(success=True,
                                                                                     map=affordance_map)),
                   'validate': _FakeClient('/validate_grasps', ValidateGrasps.Response, validate)}
        planner = Planner(clients, PlanSettings(validate_batch=CANDIDATES, hold_sampling=share), _Logger())
        result = planner.plan('plan-1', xyz_to_cloud(points, header), None, 'hold it by the handle', HAND,
                              CANDIDATES, 5)
        return result, clients['sample'].requests, clients['validate'].requests

    result, requests, validated = plan(0.5)
    whole, on_part = requests
    assert (whole.num_grasps, whole.seed) == (CANDIDATES, 5)
    assert (on_part.num_grasps, on_part.seed) == (CANDIDATES // 2, 6)
    assert np.allclose(cloud_to_xyz(on_part.cloud), points[cap > 0])   # the hold part's points, same frame
    assert on_part.cloud.header.frame_id == header.frame_id
    assert sorted(g.id for r in validated for g in r.grasps.grasps) == list(range(CANDIDATES))  # ids unique
    assert 'sample_hold_part' in result.timings
    _, requests, _ = plan(0.0)
    assert len(requests) == 1                                            # off: the whole cloud only
