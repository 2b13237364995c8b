"""affordance_node over real DDS: the installed executable answers good and bad requests."""
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from ros_handshake import handshake

ROOT = Path(__file__).resolve().parents[2]
EXECUTABLE = ROOT / 'install' / 'dexgrasp_affordance' / 'lib' / 'dexgrasp_affordance' / 'affordance_node'
DOMAIN_ID = '42'  # 40-49 belong to the affordance tests; other packages' tests use other domains


@pytest.fixture(scope='module')
def ros_env():
    """Return the environment of this module's ROS processes: a private DDS domain."""
    os.environ['ROS_DOMAIN_ID'] = DOMAIN_ID
    env = dict(os.environ)
    return env


@pytest.fixture(scope='module')
def node_process(ros_env, tiny_checkpoint):
    """Start the installed node (with a tiny checkpoint: the test checks plumbing, not accuracy)."""
    assert EXECUTABLE.is_file(), f'{EXECUTABLE} missing: build with colcon first (see the package README)'
    process = subprocess.Popen(
        [str(EXECUTABLE), '--ros-args', '-r', '__ns:=/dexgrasp', '-p', f'checkpoint:={tiny_checkpoint}',
         '-p', 'threshold:=0.3'],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield process
    process.terminate()
    try:
        output, _ = process.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
    print(output)


@pytest.fixture(scope='module')
def client_node(ros_env, node_process):
    """Return an rclpy node in this process with a ready service client."""
    import rclpy
    from dexgrasp_msgs.srv import SegmentAffordance
    rclpy.init()
    node = rclpy.create_node('affordance_test_client')
    client = node.create_client(SegmentAffordance, '/dexgrasp/segment_affordance')
    deadline = time.monotonic() + 60.0
    while not client.wait_for_service(timeout_sec=1.0):
        assert node_process.poll() is None, 'affordance_node exited during start-up'
        assert time.monotonic() < deadline, 'service /dexgrasp/segment_affordance did not appear in 60 s'
    handshake(node, client, SegmentAffordance.Request(cloud=_cloud(np.zeros((0, 3), np.float32)), text=''))
    yield node, client
    node.destroy_node()
    rclpy.try_shutdown()


def _cloud(points, frame='camera_optical'):
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    from std_msgs.msg import Header
    header = Header(frame_id=frame)
    header.stamp.sec = 1234
    return xyz_to_cloud(points, header)


def _call(client_node, cloud, text):
    import rclpy
    from dexgrasp_msgs.srv import SegmentAffordance
    node, client = client_node
    future = client.call_async(SegmentAffordance.Request(cloud=cloud, text=text))
    rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
    assert future.done(), f'no answer to {text!r} within 60 s'
    return future.result()


def _mug_points():
    from dexgrasp_affordance.data.dataset import procedural_object
    points, _ = procedural_object('mug', [0, 0, 0])
    return points[:800] + np.array([0.1, 0.0, 0.6], np.float32)


def test_good_request_gets_a_stamped_map(client_node):
    from dexgrasp_hands.cloud_msgs import cloud_to_fields
    response = _call(client_node, _cloud(_mug_points()), 'grasp')
    assert response.success, response.message
    assert response.map.header.frame_id == 'camera_optical' and response.map.header.stamp.sec == 1234
    assert response.map.cloud.header.frame_id == 'camera_optical'
    fields = cloud_to_fields(response.map.cloud)
    assert set(fields) == {'x', 'y', 'z', 'score', 'hold', 'free'} and len(fields['score']) == 800
    for name in ('score', 'hold', 'free'):
        assert ((fields[name] >= 0) & (fields[name] <= 1)).all()
    assert response.map.label == 'grasp' and response.map.threshold == pytest.approx(0.3)
    assert response.map.nearest_labels[0] == 'grasp'
    assert response.map.nearest_similarities[0] == pytest.approx(1.0, abs=1e-3)
    # "grasp" is a phrasing of the pick-up task: hold any handle or body, keep nothing free.
    assert (response.map.task, response.map.task_similarity) == ('pick_up', pytest.approx(1.0))
    assert 'grasp' in response.map.hold_labels and list(response.map.free_labels) == []
    assert response.map.task_threshold == pytest.approx(0.99) and not fields['free'].any()


def test_a_task_text_carries_its_hold_and_free_parts(client_node):
    from dexgrasp_hands.cloud_msgs import cloud_to_fields
    response = _call(client_node, _cloud(_mug_points()), 'pour me some water')
    assert response.success, response.message
    assert response.map.task == 'pour' and 0.5 < response.map.task_similarity < 1.0
    assert set(response.map.hold_labels) == {'grasp', 'wrap_grasp'}
    assert set(response.map.free_labels) == {'pourable', 'contain'}
    assert response.map.nearest_tasks[0] == 'pour' and 'task pour' in response.message
    assert set(cloud_to_fields(response.map.cloud)) >= {'hold', 'free'}


@pytest.mark.parametrize('case, text, expected', [
    ('empty cloud', 'grasp', 'has 0 points'),
    ('NaN cloud', 'grasp', 'NaN'),
    ('mug', '', 'text is empty'),
    ('mug', 'xqzv blorft', 'matches no known task or affordance'),
])
def test_bad_requests_are_refused_with_a_reason(client_node, case, text, expected):
    points = {'empty cloud': np.zeros((0, 3), np.float32), 'NaN cloud': np.full((200, 3), np.nan, np.float32),
              'mug': _mug_points()}[case]
    response = _call(client_node, _cloud(points), text)
    assert not response.success
    assert expected in response.message, response.message


def test_node_still_serves_after_bad_input_and_runs_topic_mode(client_node, node_process):
    import rclpy
    from dexgrasp_msgs.msg import AffordanceMap
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String
    node, _ = client_node
    assert node_process.poll() is None
    received = []
    node.create_subscription(AffordanceMap, '/dexgrasp/affordance_node/map', received.append,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_publisher(String, '/dexgrasp/affordance_node/text', latched).publish(String(data='pour'))
    clouds = node.create_publisher(PointCloud2, '/dexgrasp/object_cloud', qos_profile_sensor_data)
    deadline = time.monotonic() + 40.0
    while not received and time.monotonic() < deadline:
        clouds.publish(_cloud(_mug_points(), frame='table'))
        rclpy.spin_once(node, timeout_sec=0.5)
    assert received, 'no AffordanceMap on /dexgrasp/affordance_node/map within 40 s'
    assert received[0].header.frame_id == 'table' and received[0].label == 'pour'
    assert received[0].nearest_labels[0] == 'pourable'


def test_parameters_are_validated(client_node):
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    node, _ = client_node
    client = node.create_client(SetParameters, '/dexgrasp/affordance_node/set_parameters')
    assert client.wait_for_service(timeout_sec=20.0)

    def set_parameter(name, value):
        kind, field = {float: (ParameterType.PARAMETER_DOUBLE, 'double_value'),
                       int: (ParameterType.PARAMETER_INTEGER, 'integer_value'),
                       str: (ParameterType.PARAMETER_STRING, 'string_value')}[type(value)]
        parameter = Parameter(name=name, value=ParameterValue(type=kind, **{field: value}))
        future = client.call_async(SetParameters.Request(parameters=[parameter]))
        rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
        return future.result().results[0]

    assert not set_parameter('threshold', 2.0).successful
    refused = set_parameter('checkpoint', '/nonexistent/model.pt')
    assert not refused.successful and 'does not exist' in refused.reason
    assert not set_parameter('device', 'tpu').successful
    assert not set_parameter('text_mode', 'telepathy').successful
    assert set_parameter('threshold', 0.4).successful
    assert not set_parameter('rotations', 0).successful
    assert not set_parameter('rotations', 17).successful
    assert set_parameter('rotations', 4).successful      # the ensemble of four orientations serves
    response = _call(client_node, _cloud(_mug_points()), 'pour')
    assert response.success, response.message
    assert response.map.cloud.width * response.map.cloud.height == 800
