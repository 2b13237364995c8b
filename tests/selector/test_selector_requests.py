"""selector_node on its own answers every bad request with a reason, and names a missing peer's stage."""
import time

import numpy as np
import pytest
from dexgrasp_msgs.srv import PlanFunctionalGrasp
from std_msgs.msg import Header

from dexgrasp_hands.cloud_msgs import xyz_to_cloud
from ros_harness import NodeProcess, RosClient

DOMAIN_ID = 71
SERVICE = '/dexgrasp/plan_functional_grasp'


@pytest.fixture(scope='module')
def selector(tmp_path_factory):
    node = NodeProcess('dexgrasp_selector', 'selector_node', DOMAIN_ID,
                       {'sample_timeout_s': 2.0, 'max_candidates': 512, 'service_wait_s': 2.0},
                       tmp_path_factory.mktemp('logs') / 'selector.log')
    client = RosClient(DOMAIN_ID)
    _handshake(client)
    yield client
    client.close()
    node.stop()


def _handshake(client, timeout_s: float = 60.0) -> None:
    """Send empty plan requests (refused at once) until one is answered (as tests/ros_handshake.py).

    The selector has just started: Fast DDS can drop its first answers (ros2/rmw_fastrtps#390), as it once
    did this module's first case (no answer in 30 s).
    """
    probe = client.node.create_client(PlanFunctionalGrasp, SERVICE)
    assert probe.wait_for_service(timeout_sec=timeout_s), f'{SERVICE} never came up'
    deadline = time.monotonic() + timeout_s
    while True:
        future = probe.call_async(PlanFunctionalGrasp.Request())
        if client.spin_until(future.done, 5.0):
            break
        probe.remove_pending_request(future)
        assert time.monotonic() < deadline, f'{SERVICE} did not answer within {timeout_s:.0f} s of appearing'
    client.node.destroy_client(probe)


def _cloud(points=None):
    points = np.random.default_rng(0).normal(scale=0.03, size=(500, 3)) if points is None else points
    return xyz_to_cloud(points, Header(frame_id='camera'))


def _plan(selector, **fields):
    request = PlanFunctionalGrasp.Request(**{'affordance': 'pour', 'hand': 'allegro', 'cloud': _cloud(),
                                             **fields})
    return selector.call(PlanFunctionalGrasp, SERVICE, request, timeout_s=30.0)


@pytest.mark.parametrize('fields, reason', [
    ({'affordance': ''}, 'affordance text is empty'),
    ({'hand': 'robotiq_2f'}, "unknown hand 'robotiq_2f'"),
    ({'num_candidates': 100000}, 'num_candidates 100000 is out of range 1..512'),
    ({'cloud': _cloud(np.full((500, 3), np.nan))}, '500 of 500 points with NaN'),
    ({'cloud': _cloud(np.zeros((3, 3)))}, 'cloud has 3 points; need at least 64'),
])
def test_bad_requests_get_a_reason(selector, fields, reason):
    response = _plan(selector, **fields)
    assert not response.success
    assert reason in response.message


def test_cloud_without_z_field_is_named(selector):
    cloud = _cloud()
    cloud.fields = cloud.fields[:2]
    response = _plan(selector, cloud=cloud)
    assert not response.success and "lacks field(s) ['z']" in response.message


def test_empty_cloud_without_a_camera_says_so(selector):
    response = _plan(selector, cloud=_cloud(np.zeros((0, 3))))
    assert not response.success
    assert 'empty cloud and nothing has arrived on /dexgrasp/object_cloud' in response.message


def test_missing_peer_names_the_stage(selector):
    response = _plan(selector)
    assert not response.success
    assert response.message.startswith('sample: service /dexgrasp/sample_grasps is not available')
