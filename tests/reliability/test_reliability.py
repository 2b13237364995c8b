"""Reliability over real DDS, the four installed nodes as processes.

The corpus of bad and extreme inputs for every service and the action, 32 concurrent plans, frames and
seeds, abandoned validations, the selector stopped and killed, and a peer stopped or killed while a plan waits
for it.

The same code is ``benchmark_reliability`` (dexgrasp_selector.reliability), which prints these figures.
"""
import os
import signal

import numpy as np
import pytest

from dexgrasp_selector.graph import example_cloud_path
from dexgrasp_selector import reliability

DOMAIN_ID = '77'
MIN_CASES = 40


@pytest.fixture(scope='module')
def runner(tmp_path_factory):
    previous = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = DOMAIN_ID
    graph = reliability.RunningGraph(tmp_path_factory.mktemp('reliability_logs'))
    runner = None
    try:
        runner = reliability.Runner(graph)
        runner.wait_for_servers(300.0)
        yield runner
    finally:
        if runner is not None:
            runner.close()
        graph.stop()
        if previous is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = previous


@pytest.fixture(scope='module')
def points():
    return np.load(example_cloud_path())['points']


def test_the_corpus_is_answered_without_crash_hang_or_wrong_answer(runner, points):
    grasps = reliability.sample_good_grasps(runner, points)
    cases = reliability.corpus(points, grasps)
    outcomes = reliability.run_corpus(runner, cases, timeout_s=60.0)
    table = reliability.summarize(outcomes)
    print(reliability.format_table(table, {}, [], {}))
    assert set(table) == {'sample', 'segment', 'validate', 'plan', 'action'}
    for service, row in table.items():
        assert row['tried'] >= MIN_CASES, (service, row['tried'])
        assert row['answered'] == row['tried'], (service, row)
        assert row['crashes'] == 0 and row['hangs'] == 0, (service, row)
        assert row['wrong'] == 0, (service, row['wrong_cases'])
    assert not runner.graph.dead()
    by_name = {(o.case.service, o.case.name): o for o in outcomes}
    # The three clouds that used to kill sampler_node are refused by name.
    assert 'point_step is 4 bytes' in by_name['sample', 'point_step 4 for 12 bytes of fields'].message
    assert "field 'x' has count 3" in by_name['sample', 'x field with count 3'].message
    assert 'millimetres?' in by_name['segment', 'millimetres'].message
    assert 'planar' in by_name['plan', 'planar points'].message


def test_the_largest_cloud_a_message_may_carry_is_downsampled_and_answered(runner, points):
    from dexgrasp_msgs.srv import SampleGrasps, SegmentAffordance
    from dexgrasp_hands.cloud_msgs import CloudCheck
    largest = reliability.worst_case_cloud(points, CloudCheck().max_message_points)
    cloud = reliability._plan_request(largest).cloud
    requests = (('sample', SampleGrasps.Request(cloud=cloud, hand='allegro', num_grasps=4, seed=0)),
                ('segment', SegmentAffordance.Request(cloud=cloud, text='pour')))
    for service, request in requests:
        outcome = runner.run(reliability.Case(service, 'largest cloud', request, 'accept'), 120.0)
        assert outcome.answered and outcome.success, (service, outcome.message)
    assert not runner.graph.dead()


def test_32_concurrent_plans_are_all_answered_unmixed(runner, points):
    result = reliability.concurrent_plans(runner, points, 32, timeout_s=600.0)
    print(result)
    assert result['answered'] == 32
    assert result['mixed'] == 0
    assert result['planned'] >= 1 and result['planned'] + result['busy'] == 32
    assert result['succeeded'] == result['planned'], result['messages']
    assert result['busy_slowest_s'] < 5.0


def _plan(runner, points, seed=0, frame='base', candidates=16):
    from dexgrasp_msgs.srv import PlanFunctionalGrasp
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    request = PlanFunctionalGrasp.Request(cloud=xyz_to_cloud(points, Header(frame_id=frame)),
                                          affordance='pour', hand='allegro', num_candidates=candidates,
                                          seed=seed)
    done, result = runner.send(reliability.Case('plan', 'plan', request))
    assert runner.spin_until(done, 300.0), 'no answer'
    response = result()
    assert response.success, response.message
    return response


def _position(grasp) -> np.ndarray:
    p = grasp.pose.pose.position
    return np.array([p.x, p.y, p.z])


def test_an_object_at_0_2_5_100_m_gets_the_same_plan_in_its_frame(runner, points):
    reference = _plan(runner, points)
    valid = {grasp.id for grasp in reference.candidates.grasps}
    for distance in (2.0, 5.0, 100.0):
        offset = np.float32([distance, 0.0, 0.0])
        response = _plan(runner, points + offset)
        assert response.best_grasp.id == reference.best_grasp.id, response.message
        assert response.best_grasp.pose.header.frame_id == 'base'
        # Physics refines the pose on a collision model rebuilt from the differently quantized cloud: the
        # same grasp to within a millimetre (0.3 mm measured with the Poisson model).
        np.testing.assert_allclose(_position(response.best_grasp) - offset, _position(reference.best_grasp),
                                   atol=1e-3)
        # The float32 cloud is quantized differently out there (a 0.5 um grid at 5 m, 8 um at 100 m) and the
        # collision model is rebuilt from it: a borderline grasp of 16 may flip, two at 100 m (measured with
        # the harvested sampler: none at 2 m, grasp 0 at 5 m, grasps 0 and 10 at 100 m).
        flipped = {grasp.id for grasp in response.candidates.grasps} ^ valid
        assert len(flipped) <= (2 if distance >= 100 else 1), response.message


def test_a_seeded_plan_is_the_same_warm_and_after_the_peers_restart(runner, points):
    first = _plan(runner, points, seed=11)
    warm = _plan(runner, points, seed=11)
    for name in ('sampler_node', 'physics_node', 'affordance_node'):
        process = runner.graph.process(name)
        os.kill(process.pid, signal.SIGINT)
        process.wait(timeout=30)
        runner.graph.restart(name)
    runner.spin_until(lambda: False, 2.0)
    runner.wait_for_servers(300.0)
    cold = _plan(runner, points, seed=11)
    for other in (warm, cold):
        assert other.best_grasp.id == first.best_grasp.id, other.message
        np.testing.assert_array_equal(_position(other.best_grasp), _position(first.best_grasp))
        assert [g.id for g in other.candidates.grasps] == [g.id for g in first.candidates.grasps]
        assert other.message == first.message


# Bounds on what the benchmark measures (1 to 2 s), generous so that a loaded machine does not fail them.
FAULT_LIMIT_S = 10.0


@pytest.mark.parametrize('how, words', [('timeout', "caller's timeout_s 2 s passed"),
                                        ('cancel', "call 'reliability-cancel' was cancelled by its caller")])
def test_a_validation_stops_when_its_caller_timed_out_or_cancelled(runner, points, how, words):
    grasps = reliability.sample_good_grasps(runner, points)
    result = reliability.stopped_validation(runner, grasps, points, how)
    print(result)
    assert result['message'].startswith('stopped:') and words in result['message'], result
    # 1024 grasps take minutes to validate; a stop waits at most for the refinement or a running chunk.
    assert result['after_stop_s'] < 60.0, result


def test_a_plan_that_gave_up_on_physics_does_not_hold_up_the_next_plan(runner, points):
    result = reliability.abandoned_validation(runner, points, timeout_s=3.0)
    print(result)
    assert result['abandoned'].startswith('validate:'), result
    assert result['next_succeeded'], result
    assert result['next_plan_s'] < 60.0, result       # behind the whole abandoned validation: minutes


@pytest.mark.parametrize('stage', ['sample', 'validate'])
def test_a_selector_stopped_aborts_its_goals(runner, points, stage):
    result = reliability.selector_stopped(runner, points, signal.SIGTERM, stage)
    print(result)
    assert result['status'] == 'ABORTED' and 'shutting down' in result['message'], result
    assert f'waiting for /dexgrasp/{stage}' in result['message'], result
    assert result['seconds'] < FAULT_LIMIT_S, result


def test_a_selector_killed_vanishes_for_its_clients_and_comes_back(runner, points):
    result = reliability.selector_stopped(runner, points, signal.SIGKILL)      # restarts it
    print(result)
    assert result['status'] == 'server gone', result
    assert result['seconds'] < FAULT_LIMIT_S, result
    assert _plan(runner, points).success


def _peer_gone(message: str) -> bool:
    """Tell whether the validate stage failed because its peer stopped (vanished, or said it shuts down).

    A stopped physics node answers the validation it holds when its workers close before the service does
    (a race of milliseconds); it must say so, never "internal error".
    """
    return message.startswith('validate:') and ('went away' in message or 'shutting down' in message)


def test_a_peer_stopped_mid_validation_fails_the_stage_within_2_s(runner, points):
    try:
        result = reliability.dead_peer(runner, points, signal.SIGINT)
    finally:                          # whatever happened, the tests after this one need a physics node
        reliability.restart_node(runner, 'physics_node')
    print(result)
    assert _peer_gone(result['message']), result
    assert result['seconds'] < 2.0, result


def test_a_plan_queued_behind_a_busy_peer_fails_once_the_peer_is_stopped(runner, points):
    grasps = reliability.sample_good_grasps(runner, points)
    try:
        result = reliability.busy_peer_stopped(runner, points, grasps, signal.SIGINT)
    finally:
        reliability.restart_node(runner, 'physics_node')
    print(result)
    assert _peer_gone(result['message']), result
    assert result['seconds'] < FAULT_LIMIT_S, result       # was the handshake's 10 s, then the failure


def test_a_peer_killed_mid_validation_fails_the_stage_quickly(runner, points):
    result = reliability.dead_peer(runner, points, signal.SIGKILL)      # leaves physics down: the last test
    print(result)
    assert result['message'].startswith('validate: /dexgrasp/validate_grasps went away'), result
    assert result['seconds'] < FAULT_LIMIT_S, result
    assert result['workers_left_after_5_s'] == 0, result
