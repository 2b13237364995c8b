"""The four nodes as separate processes over real DDS: plans, concurrency, a dying peer, bag replay."""
import copy
from pathlib import Path
import re
import threading
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from dexgrasp_msgs.action import PlanFunctionalGrasp as PlanAction
from dexgrasp_msgs.msg import Grasp
from dexgrasp_msgs.srv import PlanFunctionalGrasp
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header, String
from visualization_msgs.msg import MarkerArray

from dexgrasp_hands.cloud_msgs import xyz_to_cloud
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_selector import bags
from dexgrasp_selector.graph import example_cloud_path, SERVICES, true_mesh_note, true_parts_note
from ros_harness import NodeProcess, RosClient

DOMAIN_ID = 72
PLAN = '/dexgrasp/plan_functional_grasp'
CANDIDATES = 32
# About 40 % of the shipped sampler's grasps pass the physics test on the test objects, so 32 candidates
# almost always hold a valid one; sampling and simulation are deterministic per seed, so these plans do.
PEERS = {
    'sampler_node': ('dexgrasp_sampler', {}),
    'physics_node': ('dexgrasp_physics', {'workers': 1}),
    'affordance_node': ('dexgrasp_affordance', {}),
    'selector_node': ('dexgrasp_selector', {'sample_timeout_s': 60.0, 'validate_timeout_s': 120.0,
                                            'num_candidates': CANDIDATES, 'topic_seed': 0}),
}


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    logs = tmp_path_factory.mktemp('graph_logs')
    nodes = {name: NodeProcess(package, name, DOMAIN_ID, parameters, logs / f'{name}.log')
             for name, (package, parameters) in PEERS.items()}
    client = RosClient(DOMAIN_ID)
    known = lambda: {name for name, _ in client.node.get_service_names_and_types()}  # noqa: E731
    assert client.spin_until(lambda: set(SERVICES) <= known(), 180.0), f'services up: {known()}; logs {logs}'
    yield client, nodes, logs
    client.close()
    for node in nodes.values():
        node.stop()


@pytest.fixture(scope='module')
def mug_points():
    return np.load(example_cloud_path())['points']


def _request(points, frame='camera', hand='allegro', seed=0, affordance='pour'):
    cloud = xyz_to_cloud(points, Header(frame_id=frame))
    return PlanFunctionalGrasp.Request(cloud=cloud, affordance=affordance, hand=hand,
                                       num_candidates=CANDIDATES, seed=seed)


def _assert_arm_ready(grasp, frame):
    """Check the arm planner's approach: unit direction, distance, pre-grasp pose backed off along it."""
    direction = np.array([grasp.approach_direction.vector.x, grasp.approach_direction.vector.y,
                          grasp.approach_direction.vector.z])
    assert grasp.approach_direction.header.frame_id == frame and grasp.pregrasp_pose.header.frame_id == frame
    assert abs(np.linalg.norm(direction) - 1.0) < 1e-6 and grasp.approach_distance_m > 0.0
    at, before = grasp.pose.pose.position, grasp.pregrasp_pose.pose.position
    moved = np.array([at.x - before.x, at.y - before.y, at.z - before.z])
    assert np.allclose(moved, grasp.approach_distance_m * direction, atol=1e-6)


def _assert_valid_stamped(response, frame, hand):
    assert response.success, response.message
    best = response.best_grasp
    assert best.pose.header.frame_id == frame and best.hand_name == hand
    _assert_arm_ready(best, frame)
    assert list(best.posture.name) == HandModel(hand).joint_names
    assert best.quality.physics_checked and best.quality.physics_valid
    assert best.quality.affordance_checked and best.quality.contact_points > 0
    assert response.affordance_map.header.frame_id == frame
    assert {t.stage for t in response.timings} >= {'sample', 'validate', 'segment', 'select'}


def test_plan_returns_a_valid_stamped_grasp(graph, mug_points):
    client, _, _ = graph
    response = client.call(PlanFunctionalGrasp, PLAN, _request(mug_points), timeout_s=300.0)
    _assert_valid_stamped(response, 'camera', 'allegro')
    # run_graph's check against the example's true parts counts contact as the functional judge does: the
    # selector's aligned distance where the hand also faces the surface, so a subset of the selector's.
    labels = np.load(example_cloud_path())['part_labels']
    note = true_parts_note(response, mug_points.astype(np.float32), labels)
    quality = response.best_grasp.quality
    held, touched = map(int, re.search(r'(\d+) of (\d+) contact points on hold parts', note).groups())
    assert held <= touched <= quality.contact_points, (note, quality)
    # ... and its check on the true mesh (issue 26): physics judged the cloud's model, this the real mug.
    example = np.load(example_cloud_path())
    mesh = example['mesh_vertices'], example['mesh_faces']
    note = true_mesh_note(response, *mesh)
    assert re.match(r'on the true mesh: (holds \(|FAILS \(.+; )penetration [\d.]+ mm\)$', note), note
    away = copy.deepcopy(response)
    away.best_grasp.pose.pose.position.x += 1.0          # a metre off the mug: nothing to hold
    assert true_mesh_note(away, *mesh).startswith('on the true mesh: FAILS (')


def test_two_concurrent_plans_are_both_answered_unmixed(graph, mug_points):
    client, _, _ = graph
    plan_client = client.node.create_client(PlanFunctionalGrasp, PLAN)
    first = plan_client.call_async(_request(mug_points, frame='left', hand='allegro', seed=1))
    second = plan_client.call_async(_request(mug_points + 0.3, frame='right', hand='barrett', seed=2))
    assert client.spin_until(lambda: first.done() and second.done(), 600.0)
    _assert_valid_stamped(first.result(), 'left', 'allegro')
    _assert_valid_stamped(second.result(), 'right', 'barrett')


def _set_selector_parameter(client, name: str, value: float) -> None:
    setter = client.node.create_client(SetParameters, '/dexgrasp/selector_node/set_parameters')
    parameter = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                          double_value=value))
    future = setter.call_async(SetParameters.Request(parameters=[parameter]))
    assert client.spin_until(future.done, 10.0) and future.result().results[0].successful
    client.node.destroy_client(setter)


def test_a_killed_peer_is_named_and_a_restart_recovers(graph, mug_points):
    client, nodes, logs = graph
    plan_client = client.node.create_client(PlanFunctionalGrasp, PLAN)
    _set_selector_parameter(client, 'sample_timeout_s', 5.0)
    try:
        slow = _request(mug_points, seed=3)
        slow.num_candidates = 1024                 # long enough to be killed while it samples
        started = time.monotonic()
        future = plan_client.call_async(slow)
        client.spin_until(lambda: False, 1.0)
        nodes['sampler_node'].kill()
        assert client.spin_until(future.done, 60.0)
        assert not future.result().success
        assert future.result().message.startswith('sample:'), future.result().message
        assert time.monotonic() - started < 30.0
    finally:
        nodes['sampler_node'] = NodeProcess('dexgrasp_sampler', 'sampler_node', DOMAIN_ID, {},
                                            logs / 'sampler_node_restarted.log')
        _set_selector_parameter(client, 'sample_timeout_s', 60.0)
    # The graph still lists the dead server for a while, so wait for the new process to say it is ready.
    restarted_log = logs / 'sampler_node_restarted.log'
    assert client.spin_until(lambda: 'ready:' in restarted_log.read_text(), 120.0), 'sampler did not restart'
    client.spin_until(lambda: False, 2.0)
    response = client.call(PlanFunctionalGrasp, PLAN, _request(mug_points, seed=0), timeout_s=300.0)
    _assert_valid_stamped(response, 'camera', 'allegro')


def test_bag_replay_answers_every_request_and_records_to_a_bag(graph, tmp_path):
    client, _, _ = graph
    best, statuses = [], []
    result_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
    client.node.create_subscription(Grasp, '/dexgrasp/selector_node/best_grasp', best.append, result_qos)
    client.node.create_subscription(String, '/dexgrasp/selector_node/status', statuses.append, result_qos)
    bag = Path(example_cloud_path()).parent / 'inputs_bag'
    texts = [m.data for topic, m, _ in bags.read_bag(bag) if topic == bags.EXAMPLE_TEXT_TOPIC]
    replayer = threading.Thread(target=bags.replay, args=(client.node, bag, 1.0))
    replayer.start()
    # ~/status has one line for every plan; those of the bag's texts end with ", topic)".
    topic_answers = lambda: [s for s in statuses if s.data.endswith(', topic)')]  # noqa: E731
    assert client.spin_until(lambda: len(topic_answers()) >= len(texts) and not replayer.is_alive(), 600.0), \
        f'{len(topic_answers())} answers for {len(texts)} requests'
    statuses = topic_answers()
    succeeded = [s.data for s in statuses if ' succeeded: ' in s.data]
    answers = [s.data for s in statuses]
    # Topic plans run concurrently, so their answers come in the order they finish: one per request.
    assert all(sum(answer.startswith(f'{text!r} ') for answer in answers) == 1 for text in texts), answers
    assert succeeded, f'no bag request succeeded: {[s.data for s in statuses]}'
    assert client.spin_until(lambda: len(best) >= len(succeeded), 20.0)
    assert all(grasp.pose.header.frame_id == 'mug_camera' for grasp in best)
    records = [('/dexgrasp/selector_node/best_grasp', g, i) for i, g in enumerate(best)]
    records += [('/dexgrasp/selector_node/status', m, 100 + i) for i, m in enumerate(statuses)]
    out = bags.write_bag(tmp_path / 'outputs', records)
    back = [m for _, m, _ in bags.read_bag(out)]
    assert back == best + statuses


def test_empty_request_cloud_uses_the_latest_camera_cloud(graph, mug_points):
    client, _, _ = graph
    camera = client.node.create_publisher(PointCloud2, '/dexgrasp/object_cloud', qos_profile_sensor_data)
    markers = []
    client.node.create_subscription(MarkerArray, '/dexgrasp/selector_node/markers', markers.append, 10)
    cloud = xyz_to_cloud(mug_points, Header(frame_id='head_camera'))
    assert client.spin_until(lambda: camera.get_subscription_count() > 0, 20.0)
    for _ in range(5):                       # best-effort: send a few, as a camera would
        camera.publish(cloud)
        client.spin_until(lambda: False, 0.1)
    request = PlanFunctionalGrasp.Request(affordance='pour', hand='allegro', num_candidates=CANDIDATES,
                                          seed=0)
    response = client.call(PlanFunctionalGrasp, PLAN, request, timeout_s=300.0)
    _assert_valid_stamped(response, 'head_camera', 'allegro')
    # Markers are drawn after the answer, so a late array of an earlier test's plan may still come first:
    # wait for this plan's, in the camera cloud's frame, and check that no array mixes frames.
    frames = lambda array: {m.header.frame_id for m in array.markers if m.ns}  # noqa: E731
    assert client.spin_until(lambda: any(frames(array) == {'head_camera'} for array in markers), 20.0)
    ours = next(array for array in markers if frames(array) == {'head_camera'})
    assert {'hand', 'affordance', 'contact'} <= {marker.ns for marker in ours.markers}
    assert all(len(frames(array)) <= 1 for array in markers)


def test_action_reports_each_stage_and_can_be_cancelled(graph, mug_points):
    client, _, _ = graph
    action = ActionClient(client.node, PlanAction, PLAN)
    assert action.wait_for_server(timeout_sec=20.0)
    stages = []
    goal = PlanAction.Goal(cloud=xyz_to_cloud(mug_points, Header(frame_id='camera')), affordance='pour',
                           hand='allegro', num_candidates=CANDIDATES, seed=6)
    sent = action.send_goal_async(goal, feedback_callback=lambda f: stages.append(f.feedback.stage))
    assert client.spin_until(sent.done, 20.0) and sent.result().accepted
    result = sent.result().get_result_async()
    assert client.spin_until(result.done, 300.0)
    _assert_valid_stamped(result.result().result, 'camera', 'allegro')
    # best-first validation (the default) needs the affordance map before physics: segment comes first then
    assert stages[:4] in (['sample', 'validate', 'segment', 'select'],
                          ['sample', 'segment', 'validate', 'select'])
    # A plan of 32 candidates can end (0.5 s on an idle machine) before the cancel arrives: 512 candidates
    # keep the sampler busy for about a second, while the plan waits on it and looks at the cancel.
    goal.num_candidates = 512
    cancelled_goal = action.send_goal_async(goal)
    assert client.spin_until(cancelled_goal.done, 20.0)
    handle = cancelled_goal.result()
    cancel = handle.cancel_goal_async()
    assert client.spin_until(cancel.done, 20.0)
    final = handle.get_result_async()
    assert client.spin_until(final.done, 300.0)
    assert final.result().status == GoalStatus.STATUS_CANCELED
    assert not final.result().result.success and 'cancel' in final.result().result.message


def test_the_example_plan_client_logs_an_arm_ready_grasp(graph, mug_points):
    client, _, logs = graph
    camera = client.node.create_publisher(PointCloud2, '/dexgrasp/object_cloud', qos_profile_sensor_data)
    log_path = logs / 'plan_client.log'
    example = NodeProcess('dexgrasp_selector', 'plan_client', DOMAIN_ID,
                          {'affordance': 'pour', 'hand': 'allegro', 'num_candidates': CANDIDATES}, log_path)
    try:
        cloud = xyz_to_cloud(mug_points, Header(frame_id='head_camera'))
        deadline = time.monotonic() + 300.0
        while example.process.poll() is None and time.monotonic() < deadline:    # a camera at 2 Hz
            camera.publish(cloud)
            client.spin_until(lambda: False, 0.5)
        assert example.process.poll() == 0, log_path.read_text()
    finally:
        example.stop()
    log = log_path.read_text()
    assert "allegro grasp" in log and "in frame 'head_camera'" in log, log
    assert '1. pre-grasp: base link at' in log and '2. approach: 10 cm straight along' in log, log
    assert '3. grasp: base link at' in log, log


def test_the_graph_lists_the_names_of_the_readme_node_table(graph):
    """What `ros2 node list`, `ros2 service list` and `ros2 topic list` show for the launch file's graph."""
    client, _, _ = graph
    nodes = {'sampler_node', 'physics_node', 'affordance_node', 'selector_node'}
    services = set(SERVICES) | {f'/dexgrasp/{node}/set_parameters' for node in nodes}
    topics = {'/dexgrasp/object_cloud', '/dexgrasp/sampled_grasps', '/dexgrasp/grasp_candidates',
              '/dexgrasp/validated_grasps', '/dexgrasp/affordance_node/text', '/dexgrasp/affordance_node/map',
              '/dexgrasp/selector_node/affordance',
              *(f'/dexgrasp/{node}/status' for node in nodes),
              *(f'/dexgrasp/selector_node/{name}' for name in ('best_grasp', 'candidates', 'affordance_map',
                                                               'markers'))}
    listed = lambda: (set(client.node.get_node_names_and_namespaces()),  # noqa: E731
                      {name for name, _ in client.node.get_service_names_and_types()},
                      {name for name, _ in client.node.get_topic_names_and_types()})
    want_nodes = {(node, '/dexgrasp') for node in nodes}
    assert client.spin_until(lambda: want_nodes <= listed()[0] and services <= listed()[1]
                             and topics <= listed()[2], 30.0), listed()
    # the action's services live under /dexgrasp/plan_functional_grasp/_action/
    assert '/dexgrasp/plan_functional_grasp/_action/send_goal' in listed()[1]
