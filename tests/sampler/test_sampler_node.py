"""sampler_node over real DDS: the installed executable as a subprocess, a client in this process."""
import os
from pathlib import Path
import subprocess
import time

import numpy as np
import pytest

from dexgrasp_sampler.guidance import DEFAULT_GUIDANCE
from ros_handshake import handshake

ROOT = Path(__file__).resolve().parents[2]
EXECUTABLE = ROOT / 'install' / 'dexgrasp_sampler' / 'lib' / 'dexgrasp_sampler' / 'sampler_node'
DOMAIN_ID = '64'


@pytest.fixture(scope='module')
def node_client(trained):
    """Start sampler_node on the tiny checkpoint; yield (rclpy node, client); stop it afterwards."""
    if not EXECUTABLE.exists():
        pytest.fail(f'{EXECUTABLE} missing: colcon build --packages-select dexgrasp_sampler first')
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN_ID, OMP_NUM_THREADS='1')
    process = subprocess.Popen([str(EXECUTABLE), '--ros-args', '-r', '__ns:=/dexgrasp',
                                '-p', f'checkpoint:={trained["final"]}',
                                '-p', 'hand:=barrett', '-p', 'steps:=4'], env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    os.environ['ROS_DOMAIN_ID'] = DOMAIN_ID
    import rclpy
    from dexgrasp_msgs.srv import SampleGrasps
    rclpy.init()
    node = rclpy.create_node('sampler_test_client')
    client = node.create_client(SampleGrasps, '/dexgrasp/sample_grasps')
    try:
        deadline = time.monotonic() + 60
        while not client.wait_for_service(timeout_sec=0.5):
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                pytest.fail(f'sampler_node did not come up:\n{process.communicate()[0]}')
        handshake(node, client, SampleGrasps.Request(request_id='handshake'))
        yield node, client
    finally:
        node.destroy_node()
        rclpy.shutdown()
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()


def _call(node, client, cloud, hand='', num_grasps=0, seed=5):
    import rclpy
    from dexgrasp_msgs.srv import SampleGrasps
    request = SampleGrasps.Request(request_id='r1', cloud=cloud, hand=hand, num_grasps=num_grasps, seed=seed)
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=60)
    assert future.done(), 'no answer from sampler_node'
    return future.result()


def _cloud(points, frame='camera_link'):
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    from std_msgs.msg import Header
    header = Header(frame_id=frame)
    header.stamp.sec, header.stamp.nanosec = 1234, 5678
    return xyz_to_cloud(points, header)


def test_good_request_is_answered_in_the_input_frame(node_client, tiny_data):
    from dexgrasp_sampler.hand_cloud import hand_model
    node, client = node_client
    points = tiny_data.object_clouds[0] + np.array([0.4, 0.1, 0.8], np.float32)
    response = _call(node, client, _cloud(points), hand='ezgripper', num_grasps=3)
    assert response.success, response.message
    grasps = response.grasps
    assert grasps.header.frame_id == 'camera_link' and grasps.header.stamp.sec == 1234
    assert grasps.request_id == 'r1' and len(grasps.grasps) == 3
    names = hand_model('ezgripper').joint_names
    for grasp in grasps.grasps:
        assert grasp.hand_name == 'ezgripper' and grasp.hand_class == 0
        assert list(grasp.posture.name) == names
        assert grasp.pose.header.frame_id == 'camera_link'
    default = _call(node, client, _cloud(points))              # the node's default hand and count
    assert default.success and default.grasps.grasps[0].hand_name == 'barrett'
    assert len(default.grasps.grasps) == 16


def test_bad_requests_are_refused_and_the_node_keeps_serving(node_client, tiny_data):
    node, client = node_client
    points = tiny_data.object_clouds[0]
    bad = [(_cloud(points), 'no_such_hand', 2, 'no_such_hand'),
           (_cloud(points), 'allegro', 2, 'trained on'),
           (_cloud(np.zeros((0, 3))), 'barrett', 2, '0 points'),
           (_cloud(np.full((100, 3), np.nan)), 'barrett', 2, 'NaN'),
           (_cloud(points), 'barrett', 100000, 'num_grasps')]
    for cloud, hand, count, words in bad:
        response = _call(node, client, cloud, hand=hand, num_grasps=count)
        assert not response.success
        assert words in response.message, response.message
    assert _call(node, client, _cloud(points), hand='barrett', num_grasps=1).success


def _set_parameters(node, **values):
    """Set sampler_node parameters through its parameter service; return the SetParametersResult list."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    client = node.create_client(SetParameters, '/dexgrasp/sampler_node/set_parameters')
    try:
        assert client.wait_for_service(timeout_sec=20), 'no parameter service on sampler_node'
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()
                                                    for name, value in values.items()])
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=20)
        assert future.done(), 'no answer from the parameter service'
        return future.result().results
    finally:
        node.destroy_client(client)


def _get_parameters(node, *names):
    import rclpy
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    client = node.create_client(GetParameters, '/dexgrasp/sampler_node/get_parameters')
    try:
        assert client.wait_for_service(timeout_sec=20)
        future = client.call_async(GetParameters.Request(names=list(names)))
        rclpy.spin_until_future_complete(node, future, timeout_sec=20)
        return [parameter_value_to_python(value) for value in future.result().values]
    finally:
        node.destroy_client(client)


def test_topic_mode_answers_in_the_input_frame(node_client, tiny_data):
    import rclpy
    from dexgrasp_msgs.msg import GraspArray
    from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2
    node, client = node_client
    assert all(r.successful for r in _set_parameters(node, seed=11, num_grasps=5))
    received = []
    subscription = node.create_subscription(GraspArray, '/dexgrasp/sampled_grasps', received.append,
                                            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    publisher = node.create_publisher(PointCloud2, '/dexgrasp/object_cloud', qos_profile_sensor_data)
    points = tiny_data.object_clouds[0] + np.array([-0.3, 0.6, 0.2], np.float32)
    try:
        deadline = time.monotonic() + 60
        while not received and time.monotonic() < deadline:     # sensor QoS is best effort: resend
            publisher.publish(_cloud(points, frame='depth_optical_frame'))
            end = time.monotonic() + 1.0
            while not received and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.1)
        assert received, 'no GraspArray on /dexgrasp/sampled_grasps'
    finally:
        node.destroy_subscription(subscription)
        node.destroy_publisher(publisher)
        _set_parameters(node, seed=-1, num_grasps=16)
    grasps = received[0]
    assert grasps.header.frame_id == 'depth_optical_frame' and grasps.header.stamp.sec == 1234
    assert len(grasps.grasps) == 5 and {g.hand_name for g in grasps.grasps} == {'barrett'}
    assert all(g.pose.header.frame_id == 'depth_optical_frame' for g in grasps.grasps)
    # the same seed through the service gives the same grasps: the topic path is the service path
    response = _call(node, client, _cloud(points, frame='depth_optical_frame'), hand='barrett', num_grasps=5,
                     seed=11)
    assert response.success, response.message
    topic = [(g.pose.pose.position.x, g.pose.pose.position.y, g.pose.pose.position.z) for g in grasps.grasps]
    service = [(g.pose.pose.position.x, g.pose.pose.position.y, g.pose.pose.position.z)
               for g in response.grasps.grasps]
    np.testing.assert_allclose(topic, service, atol=1e-9)
    # in the input frame: the grasps sit around the moved cloud, not around the origin
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    assert np.linalg.norm(np.mean(topic, axis=0) - centre) < np.linalg.norm(centre) / 2


def test_invalid_parameters_are_refused_with_a_reason(node_client, tiny_data):
    node, client = node_client
    refused = [({'hand': 'no_such_hand'}, 'no_such_hand'), ({'hand': 'allegro'}, 'trained on'),
               ({'steps': 0}, 'steps'), ({'steps': -4}, 'steps'), ({'steps': 10 ** 6}, 'steps'),
               ({'num_grasps': 0}, 'num_grasps'), ({'sampler': 'euler'}, 'sampler'),
               ({'cloud_size': 5}, 'cloud_size'), ({'guidance': 'push'}, 'guidance mode'),
               ({'guidance_scale': 0.0}, 'scale'), ({'guidance_steps': 0}, 'last_steps')]
    for values, words in refused:
        (result,) = _set_parameters(node, **values)
        assert not result.successful, values
        assert words in result.reason, (values, result.reason)
    assert _get_parameters(node, 'hand', 'steps', 'num_grasps', 'sampler') == ['barrett', 4, 16, 'ddim']
    # guiding DDIM steps needs the DDIM sampler, whichever of the two is set first
    (result,) = _set_parameters(node, guidance='guided')
    assert result.successful
    (result,) = _set_parameters(node, sampler='ddpm')
    assert not result.successful and "needs sampler 'ddim'" in result.reason
    assert _call(node, client, _cloud(tiny_data.object_clouds[0]), hand='barrett', num_grasps=2).success
    assert all(r.successful for r in _set_parameters(node, guidance='none', sampler='ddpm'))
    (result,) = _set_parameters(node, guidance='guided+refine')
    assert not result.successful and "needs sampler 'ddim'" in result.reason
    assert all(r.successful for r in _set_parameters(node, sampler='ddim'))
    assert all(r.successful for r in _set_parameters(node, guidance=DEFAULT_GUIDANCE.mode))
    (result,) = _set_parameters(node, checkpoint='/elsewhere.pt')          # read-only after start
    assert not result.successful
    assert _call(node, client, _cloud(tiny_data.object_clouds[0]), hand='barrett', num_grasps=2).success
