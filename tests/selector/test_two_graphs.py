"""Two namespaced graphs on one DDS domain (/robot1 Allegro, /robot2 ShadowHand) answer independently.

Eight processes, the installed executables moved by nothing but ``--ros-args -r __ns:=/robotN``: every
service has exactly one server per namespace, each sampler answers with its own default hand, a camera cloud
published for one robot reaches only that robot's graph, and plans sent to both at once come back each with
its own hand, in its own frame, through its own peers.
"""
import numpy as np
import pytest
from dexgrasp_msgs.srv import PlanFunctionalGrasp, SampleGrasps
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header, String

from dexgrasp_hands.cloud_msgs import xyz_to_cloud
from dexgrasp_selector.graph import example_cloud_path, services_in
from ros_harness import NodeProcess, RosClient

DOMAIN_ID = 76
CANDIDATES = 32
ROBOTS = {'/robot1': 'allegro', '/robot2': 'shadowhand'}
PEERS = {'sampler_node': ('dexgrasp_sampler', {}), 'physics_node': ('dexgrasp_physics', {'workers': 1}),
         'affordance_node': ('dexgrasp_affordance', {}),
         'selector_node': ('dexgrasp_selector', {'sample_timeout_s': 120.0, 'validate_timeout_s': 300.0,
                                                 'segment_timeout_s': 120.0})}


@pytest.fixture(scope='module')
def graphs(tmp_path_factory):
    logs = tmp_path_factory.mktemp('two_graph_logs')
    nodes = []
    for namespace, hand in ROBOTS.items():
        for name, (package, parameters) in PEERS.items():
            if name in ('sampler_node', 'selector_node'):
                parameters = dict(parameters, hand=hand)
            nodes.append(NodeProcess(package, name, DOMAIN_ID, parameters,
                                     logs / f'{namespace[1:]}_{name}.log', namespace))
    client = RosClient(DOMAIN_ID, 'two_graphs_test_client')
    wanted = sorted(name for namespace in ROBOTS for name in services_in(namespace))
    # A name is listed as soon as a client asks for it; wait for the servers themselves.
    served = lambda: [name for name in wanted if client.node.count_services(name) > 0]  # noqa: E731
    try:
        assert client.spin_until(lambda: served() == wanted, 300.0), f'served: {served()}; logs {logs}'
        yield client
    finally:
        client.close()
        for node in nodes:
            node.stop()


@pytest.fixture(scope='module')
def mug_points():
    return np.load(example_cloud_path())['points']


def test_each_namespace_has_exactly_one_server_per_service(graphs):
    for namespace in ROBOTS:
        for service in services_in(namespace):
            assert graphs.node.count_services(service) == 1, service
    assert not any(name.startswith('/dexgrasp/') for name, _ in graphs.node.get_service_names_and_types())


def test_each_sampler_answers_with_its_own_default_hand(graphs, mug_points):
    for namespace, hand in ROBOTS.items():
        cloud = xyz_to_cloud(mug_points, Header(frame_id='cam'))
        request = SampleGrasps.Request(request_id=namespace, cloud=cloud, num_grasps=2, seed=0)
        response = graphs.call(SampleGrasps, f'{namespace}/sample_grasps', request, timeout_s=120.0)
        assert response.success, response.message
        assert {g.hand_name for g in response.grasps.grasps} == {hand}
        assert response.grasps.request_id == namespace


def test_a_cloud_for_one_robot_reaches_only_its_graph_and_plans_stay_apart(graphs, mug_points):
    statuses = {namespace: [] for namespace in ROBOTS}
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
    for namespace, received in statuses.items():
        graphs.node.create_subscription(String, f'{namespace}/selector_node/status',
                                        lambda m, received=received: received.append(m.data), latched)
    camera = graphs.node.create_publisher(PointCloud2, '/robot1/object_cloud', qos_profile_sensor_data)
    assert graphs.spin_until(lambda: camera.get_subscription_count() >= 4, 30.0)   # robot1's four nodes only
    for _ in range(3):                       # best effort, as a camera; each one is sampled in topic mode too
        camera.publish(xyz_to_cloud(mug_points, Header(frame_id='robot1_camera')))
        graphs.spin_until(lambda: False, 0.1)
    empty = PlanFunctionalGrasp.Request(affordance='pour', num_candidates=CANDIDATES, seed=0)
    refused = graphs.call(PlanFunctionalGrasp, '/robot2/plan_functional_grasp', empty, timeout_s=60.0)
    assert not refused.success and 'nothing has arrived on /robot2/object_cloud' in refused.message

    clients = {namespace: graphs.node.create_client(PlanFunctionalGrasp, f'{namespace}/plan_functional_grasp')
               for namespace in ROBOTS}
    robot2_cloud = xyz_to_cloud(mug_points + np.float32(0.2), Header(frame_id='robot2_camera'))
    futures = {'/robot1': clients['/robot1'].call_async(empty),       # the latest cloud of robot1's camera
               '/robot2': clients['/robot2'].call_async(PlanFunctionalGrasp.Request(
                   cloud=robot2_cloud, affordance='pour', num_candidates=CANDIDATES, seed=0))}
    assert graphs.spin_until(lambda: all(f.done() for f in futures.values()), 900.0), 'plans not answered'
    for namespace, hand in ROBOTS.items():
        response = futures[namespace].result()
        assert response.success, (namespace, response.message)
        assert response.best_grasp.hand_name == hand
        assert response.best_grasp.pose.header.frame_id == f'{namespace[1:]}_camera'
    assert graphs.spin_until(lambda: len(statuses['/robot1']) >= 1 and len(statuses['/robot2']) >= 2, 20.0), \
        statuses
    assert all(s.startswith("'pour' succeeded: ") for s in statuses['/robot1']), statuses
    assert len(statuses['/robot1']) == 1 and len(statuses['/robot2']) == 2, statuses   # 2: refusal + plan
