"""physics_node's topic mode over real DDS: cloud + candidates in, validated grasps out.

Every batch's outcome goes to ~/status naming its request; bad batches are refused there and with a warning
on /rosout; the node keeps serving.
"""
import time

import numpy as np
import pytest

from node_process import NAMESPACE, physics_node_process

DOMAIN_ID = '54'
WAIT_S = 90.0


class TopicClient:
    """Publishes the node's inputs and collects its validated grasps and its log lines."""

    def __init__(self):
        """Open the publishers and subscriptions the node's topic mode talks to."""
        import rclpy
        from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
        from rcl_interfaces.msg import Log
        from sensor_msgs.msg import PointCloud2
        from std_msgs.msg import String
        from dexgrasp_msgs.msg import GraspArray
        from dexgrasp_physics.physics_node import CANDIDATES_TOPIC, CLOUD_TOPIC, VALIDATED_TOPIC
        # In the node's namespace, so the node's relative topic names mean the same here.
        self.node = rclpy.create_node('physics_topic_test_client', namespace=NAMESPACE)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.cloud = self.node.create_publisher(PointCloud2, CLOUD_TOPIC, qos_profile_sensor_data)
        self.candidates = self.node.create_publisher(GraspArray, CANDIDATES_TOPIC, reliable)
        self.validated, self.logs, self.status = [], [], []
        self.node.create_subscription(GraspArray, VALIDATED_TOPIC, self.validated.append, reliable)
        self.node.create_subscription(String, f'{NAMESPACE}/physics_node/status',
                                      lambda m: self.status.append(m.data), reliable)
        self.node.create_subscription(Log, '/rosout', self._on_log, QoSProfile(depth=100))

    def _on_log(self, msg) -> None:
        if msg.name == f'{NAMESPACE[1:]}.physics_node':
            self.logs.append(msg.msg)

    def spin_until(self, done, timeout_s=WAIT_S) -> bool:
        """Spin until ``done()`` or the timeout; return whether it came true."""
        import rclpy
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.1)
            if done():
                return True
        return False

    def send(self, cloud_msg, grasps_msg) -> None:
        """Publish the cloud (best effort: a few times) and then the candidates."""
        assert self.spin_until(lambda: self.cloud.get_subscription_count() > 0
                               and self.candidates.get_subscription_count() > 0), 'node did not subscribe'
        for _ in range(5):
            self.cloud.publish(cloud_msg)
            self.spin_until(lambda: False, timeout_s=0.1)
        self.candidates.publish(grasps_msg)


@pytest.fixture(scope='module')
def topic_client(cache_dir):
    with physics_node_process(DOMAIN_ID, cache_dir):
        import rclpy
        rclpy.init()
        client = TopicClient()
        yield client
        client.node.destroy_node()
        rclpy.shutdown()


def _messages(cylinder, request_id, hand='ezgripper', points=None):
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    from dexgrasp_hands.grasp_msgs import grasp_set_to_msg
    from dexgrasp_hands.grasp_set import GraspSet
    from dexgrasp_hands.hand_model import HandModel
    from dexgrasp_hands.objects import sample_object_cloud
    from std_msgs.msg import Header
    header = Header(frame_id='object')
    points = sample_object_cloud(cylinder, 1024).points if points is None else points
    model = HandModel('ezgripper')
    far = GraspSet('ezgripper', np.eye(3)[None], [[0.5, 0.0, 0.0]], np.zeros((1, model.dof)))
    grasps = grasp_set_to_msg(far, model.joint_names, header, request_id)
    grasps.grasps[0].hand_name = hand
    return xyz_to_cloud(points, header), grasps


def _validated(client, cylinder, request_id):
    client.send(*_messages(cylinder, request_id))
    assert client.spin_until(lambda: any(m.request_id == request_id for m in client.validated)), client.logs
    outcome = f'request {request_id!r}: 0 of 1 grasps valid (paper'
    assert client.spin_until(lambda: any(line.startswith(outcome) for line in client.status)), client.status
    return next(m for m in client.validated if m.request_id == request_id)


def _refused(client, messages, request_id, expected):
    client.send(*messages)
    assert client.spin_until(lambda: any(request_id in line and expected in line for line in client.logs)), \
        client.logs
    refusal = f'request {request_id!r} refused'
    assert client.spin_until(lambda: any(line.startswith(refusal) and expected in line
                                         for line in client.status)), client.status
    assert not any(m.request_id == request_id for m in client.validated)


def test_good_candidates_come_back_validated(topic_client, cylinder):
    validated = _validated(topic_client, cylinder, 'good-1')
    assert len(validated.grasps) == 1 and validated.header.frame_id == 'object'
    quality = validated.grasps[0].quality
    assert quality.physics_checked and not quality.physics_valid
    assert list(quality.test_directions) == ['+x', '-x', '+y', '-y', '+z', '-z']
    np.testing.assert_allclose(quality.displacement_m, 0.25, atol=0.005)   # a t^2 / 2: nothing holds it
    assert quality.physics_protocol == 'paper' and 'limit 2 cm' in quality.failure_reason


def test_bad_candidates_are_refused_on_status_and_rosout_and_the_node_keeps_serving(topic_client, cylinder):
    _refused(topic_client, _messages(cylinder, 'unknown-hand', hand='pr2_gripper'), 'unknown-hand',
             'unknown hand')
    _refused(topic_client, _messages(cylinder, 'nan-cloud', points=np.full((200, 3), np.nan)), 'nan-cloud',
             'NaN')
    assert _validated(topic_client, cylinder, 'good-2').grasps[0].quality.physics_checked
