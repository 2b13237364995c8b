"""Every dexgrasp_msgs interface crosses two processes over real DDS (Fast DDS) and comes back intact."""
import os
from pathlib import Path
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from message_fill import filled
from roundtrip_types import ACTION, MESSAGE_TYPES, SERVICES

HERE = Path(__file__).parent
DOMAIN_ID = '31'
TIMEOUT_S = 20.0


@pytest.fixture(scope='module')
def ros_context():
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN_ID, PYTHONPATH=f'{HERE}:{os.environ.get("PYTHONPATH", "")}')
    peer = subprocess.Popen([sys.executable, str(HERE / 'echo_peer.py')], env=env, stdout=subprocess.PIPE,
                            text=True)
    assert peer.stdout.readline().strip() == 'ready'
    os.environ['ROS_DOMAIN_ID'] = DOMAIN_ID
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('dexgrasp_roundtrip_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    node.destroy_node()
    rclpy.shutdown(context=context)
    peer.terminate()
    try:
        peer.wait(timeout=10)
    except subprocess.TimeoutExpired:   # the echo peer's MultiThreadedExecutor once hung in its shutdown: the
        peer.kill()                     # round trips are what this module tests, not the helper's teardown
        peer.wait(timeout=10)


def _spin_until(executor, done, timeout_s=TIMEOUT_S):
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


@pytest.mark.parametrize('name', sorted(MESSAGE_TYPES))
def test_message_roundtrip(ros_context, name):
    node, executor = ros_context
    message_type = MESSAGE_TYPES[name]
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    received = []
    publisher = node.create_publisher(message_type, f'roundtrip/{name}/in', qos)
    subscription = node.create_subscription(message_type, f'roundtrip/{name}/out', received.append, qos)
    sent = filled(message_type())
    assert _spin_until(executor, lambda: publisher.get_subscription_count() > 0), 'peer never subscribed'
    assert _spin_until(executor, lambda: subscription.get_publisher_count() > 0), 'peer never published'
    deadline = time.monotonic() + TIMEOUT_S
    while not received and time.monotonic() < deadline:
        publisher.publish(sent)
        _spin_until(executor, lambda: bool(received), timeout_s=0.5)
    assert received, f'{name} did not come back'
    assert received[0] == sent
    node.destroy_publisher(publisher)
    node.destroy_subscription(subscription)


@pytest.mark.parametrize('name', sorted(SERVICES))
def test_service_roundtrip(ros_context, name):
    node, executor = ros_context
    service_type = SERVICES[name]
    client = node.create_client(service_type, f'roundtrip/{name}')
    assert client.wait_for_service(timeout_sec=TIMEOUT_S)
    future = client.call_async(filled(service_type.Request()))
    assert _spin_until(executor, future.done)
    assert future.result() == filled(service_type.Response())
    node.destroy_client(client)


def test_action_roundtrip(ros_context):
    node, executor = ros_context
    client = ActionClient(node, ACTION, 'roundtrip/plan_functional_grasp')
    assert client.wait_for_server(timeout_sec=TIMEOUT_S)
    feedback = []
    goal_future = client.send_goal_async(filled(ACTION.Goal()), feedback_callback=feedback.append)
    assert _spin_until(executor, goal_future.done)
    goal_handle = goal_future.result()
    assert goal_handle.accepted
    result_future = goal_handle.get_result_async()
    assert _spin_until(executor, result_future.done)
    assert result_future.result().result == filled(ACTION.Result())
    assert _spin_until(executor, lambda: bool(feedback))
    assert feedback[0].feedback == filled(ACTION.Feedback())
    client.destroy()
