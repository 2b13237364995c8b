"""`dexgrasp_bag replay` as its own process over real DDS: every message arrives, the last too, remapped."""
import os
import subprocess
import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, qos_profile_sensor_data, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header, String

from dexgrasp_hands.cloud_msgs import xyz_to_cloud
from dexgrasp_selector import bags
from dexgrasp_selector.graph import node_executable
from ros_harness import RosClient

DOMAIN_ID = 75
TEXTS, CLOUDS = '/bagtest/texts', '/bagtest/object_cloud'
REMAPPED = '/camera/object_cloud'
COUNT = 40


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    records = []
    for i in range(COUNT):
        stamp_ns = 1_700_000_000_000_000_000 + i * 10_000_000          # 100 Hz
        if i % 4 == 0:
            points = np.random.default_rng(i).normal(scale=0.05, size=(200, 3)).astype(np.float32)
            records.append((CLOUDS, xyz_to_cloud(points, Header(frame_id=f'cloud-{i}')), stamp_ns))
        else:
            records.append((TEXTS, String(data=f'message {i}'), stamp_ns))
    return bags.write_bag(tmp_path_factory.mktemp('bags') / 'replay_bag', records), records


@pytest.fixture(scope='module')
def client():
    client = RosClient(DOMAIN_ID, 'bag_replay_test_client')
    yield client
    client.close()


def _replay(bag_path, *ros_args):
    command = [str(node_executable('dexgrasp_selector', 'dexgrasp_bag')), 'replay', str(bag_path),
               '--rate', '1.0', '--wait-for-subscribers', '60']
    if ros_args:
        command += ['--ros-args', *ros_args]
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _receive(client, bag, cloud_topic: str, cloud_qos, *ros_args):
    path, records = bag
    texts, clouds = [], []
    subscriptions = [
        client.node.create_subscription(String, TEXTS, lambda m: texts.append(m.data),
                                        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)),
        client.node.create_subscription(PointCloud2, cloud_topic, lambda m: clouds.append(m.header.frame_id),
                                        cloud_qos)]
    try:
        process = _replay(path, *ros_args)
        assert client.spin_until(lambda: process.poll() is not None, 120.0), 'replay did not finish'
        output = process.communicate()[0]
        assert process.returncode == 0, output
        want_texts = [m.data for t, m, _ in records if t == TEXTS]
        want_clouds = [m.header.frame_id for t, m, _ in records if t == CLOUDS]
        # The replay has exited: whatever was not delivered by now never will be.
        client.spin_until(lambda: len(texts) == len(want_texts) and len(clouds) == len(want_clouds), 5.0)
        return texts, want_texts, clouds, want_clouds, output
    finally:
        for subscription in subscriptions:
            client.node.destroy_subscription(subscription)


@pytest.mark.parametrize('attempt', range(3))
def test_replay_delivers_every_message_the_last_one_too(client, bag, attempt):
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    texts, want_texts, clouds, want_clouds, output = _receive(client, bag, CLOUDS, reliable)
    assert texts == want_texts, output
    assert clouds == want_clouds, output
    assert texts[-1] == f'message {COUNT - 1}'


def test_replay_takes_ros_args_remaps_and_feeds_a_sensor_data_subscriber(client, bag):
    started = time.monotonic()
    texts, want_texts, clouds, want_clouds, output = _receive(
        client, bag, REMAPPED, qos_profile_sensor_data, '-r', f'{CLOUDS}:={REMAPPED}')
    assert REMAPPED in output and texts == want_texts, output
    # A best-effort subscriber (a camera topic's QoS) matches the reliable replay; it may lose a sample under
    # load (that is what best effort means), so only what it got is checked here.
    assert clouds and set(clouds) <= set(want_clouds), output
    assert time.monotonic() - started < 60.0
