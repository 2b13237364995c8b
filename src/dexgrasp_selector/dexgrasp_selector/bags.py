"""rosbag2 (MCAP) bags of DexGrasp inputs and outputs, written and read with ``rosbags``.

rosbag2 itself is not installable here; ``rosbags`` writes the same files (``ros2 bag play`` reads them on
a full install). Messages are stored as CDR bytes made by rclpy's own serializer, so what is replayed is
byte-for-byte what a node published.

Commands (each a ROS executable: ``--ros-args`` remaps and sets the domain as for any node)::

    dexgrasp_bag make-example OUT_DIR          # the shipped example bag (clouds + affordance requests)
    dexgrasp_bag replay BAG [--rate 1.0] [--ros-args -r /dexgrasp/object_cloud:=/camera/object_cloud]
    dexgrasp_bag record OUT_DIR TOPIC... [--duration 60]
    dexgrasp_bag info BAG

``replay`` waits until every topic of the bag has a subscriber, publishes (reliable, so both reliable and
best-effort subscribers match) and then waits until every reliable subscriber has acknowledged every
message before it exits, so the last message is delivered too.
"""
import argparse
import importlib
from pathlib import Path
import sys
import time

from ament_index_python.packages import get_package_share_directory
import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg, Stores, get_typestore

from rclpy.duration import Duration

EXAMPLE_CLOUD_TOPIC = '/dexgrasp/object_cloud'      # the launch file's graph (namespace dexgrasp)
EXAMPLE_TEXT_TOPIC = '/dexgrasp/selector_node/affordance'
EXAMPLE_REQUESTS = (('mug_camera', (0.0, 0.0, 0.5), 'pour'),
                    ('mug_camera', (0.05, -0.02, 0.45), 'hold it by the handle'))


def typestore_with_dexgrasp():
    """Return the Jazzy typestore plus dexgrasp_msgs' message definitions (from the installed package)."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = Path(get_package_share_directory('dexgrasp_msgs')) / 'msg'
    types = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'dexgrasp_msgs/msg/{path.stem}'))
    typestore.register(types)
    return typestore


def ros_type_name(message_class) -> str:
    """Return 'sensor_msgs/msg/PointCloud2' for sensor_msgs.msg.PointCloud2."""
    module = message_class.__module__.split('.')
    return f'{module[0]}/{module[1]}/{message_class.__name__}'


def message_class(type_name: str):
    """Return the rclpy class of 'pkg/msg/Type' (rosidl_runtime_py, with get_message, is not on PyPI)."""
    package, namespace, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


def write_bag(path: Path, records) -> Path:
    """Write [(topic, rclpy message, timestamp_ns)] into an MCAP rosbag2 at ``path`` (a new folder)."""
    from rclpy.serialization import serialize_message
    typestore = typestore_with_dexgrasp()
    connections = {}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, message, stamp_ns in records:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, ros_type_name(type(message)),
                                                           typestore=typestore)
            writer.write(connections[topic], stamp_ns, serialize_message(message))
    return path


def read_bag(path: Path):
    """Yield (topic, rclpy message, timestamp_ns) of every message in a rosbag2, in time order."""
    from rclpy.serialization import deserialize_message
    with Reader(path) as reader:
        for connection, stamp_ns, data in reader.messages():
            yield connection.topic, deserialize_message(data, message_class(connection.msgtype)), stamp_ns


def example_records(cloud_points: np.ndarray, start_ns: int = 1_700_000_000_000_000_000) -> list:
    """Clouds of the example mug seen from a camera, each followed by an affordance request."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header, String
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    records = []
    for i, (frame, offset, text) in enumerate(EXAMPLE_REQUESTS):
        stamp_ns = start_ns + i * 2_000_000_000
        header = Header(frame_id=frame, stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9))
        cloud = xyz_to_cloud(cloud_points + np.float32(offset), header)
        records.append((EXAMPLE_CLOUD_TOPIC, cloud, stamp_ns))
        records.append((EXAMPLE_TEXT_TOPIC, String(data=text), stamp_ns + 100_000_000))
    return records


def replay_qos(depth: int):
    """Return the replay publishers' QoS: reliable (best-effort subscribers match it too), bag-deep."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=max(1, depth), reliability=ReliabilityPolicy.RELIABLE)


def replay(node, path: Path, rate: float = 1.0, qos_for=None, wait_for_subscribers_s: float = 10.0,
           delivery_timeout_s: float = 30.0) -> int:
    """Publish a bag's messages on their topics at ``rate`` times recorded speed; return the count.

    All publishers are made first and playback starts once every topic has a subscriber (or after
    ``wait_for_subscribers_s``), so the first messages are not published into the void; at the end it
    waits (up to ``delivery_timeout_s``) until every reliable subscriber has acknowledged every message.
    ``qos_for(topic)`` overrides the publishers' QoS (default ``replay_qos``).
    """
    messages = list(read_bag(path))
    publishers = {}
    for topic, message, _ in messages:
        if topic not in publishers:
            qos = qos_for(topic) if qos_for else replay_qos(sum(t == topic for t, _, _ in messages))
            publishers[topic] = node.create_publisher(type(message), topic, qos)
    deadline = time.monotonic() + wait_for_subscribers_s
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in publishers.values()):
        time.sleep(0.05)
    time.sleep(0.2)  # matched is not yet connected for every DDS reader
    started = time.monotonic()
    first_ns = messages[0][2] if messages else 0
    for topic, message, stamp_ns in messages:
        delay = (stamp_ns - first_ns) / 1e9 / rate - (time.monotonic() - started)
        if delay > 0:
            time.sleep(delay)
        publishers[topic].publish(message)
    unacknowledged = [p.topic_name for p in publishers.values()
                      if not p.wait_for_all_acked(Duration(seconds=delivery_timeout_s))]
    if unacknowledged:
        raise TimeoutError(f'not acknowledged within {delivery_timeout_s:.0f} s on {unacknowledged}')
    return len(messages)


def _main_make_example(args) -> int:
    from dexgrasp_selector.graph import example_cloud_path
    points = np.load(example_cloud_path())['points']
    write_bag(args.out, example_records(points))
    print(f'wrote {args.out}')
    return 0


def _main_info(args) -> int:
    with Reader(args.bag) as reader:
        print(f'{args.bag}: {reader.message_count} messages, {reader.duration / 1e9:.1f} s')
        for connection in reader.connections:
            print(f'  {connection.topic}  {connection.msgtype}  {connection.msgcount}')
    return 0


def _main_replay(args) -> int:
    import rclpy
    rclpy.init(args=args.ros_args)
    node = rclpy.create_node('dexgrasp_bag_replay')
    try:
        count = replay(node, args.bag, args.rate, wait_for_subscribers_s=args.wait_for_subscribers)
        names = sorted({node.resolve_topic_name(topic) for topic, _, _ in read_bag(args.bag)})
        print(f'replayed {count} messages from {args.bag} on {", ".join(names)}, all delivered')
    except TimeoutError as error:
        print(f'dexgrasp_bag replay: {error}', file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _main_record(args) -> int:
    import rclpy
    rclpy.init(args=args.ros_args)
    node = rclpy.create_node('dexgrasp_bag_record')
    records = []
    try:
        deadline = time.monotonic() + args.duration
        subscriptions = {}
        while time.monotonic() < deadline and (args.count <= 0 or len(records) < args.count):
            for name, types in node.get_topic_names_and_types():
                if name in args.topics and name not in subscriptions:
                    subscriptions[name] = node.create_subscription(
                        message_class(types[0]), name, lambda msg, topic=name: records.append(
                            (topic, msg, node.get_clock().now().nanoseconds)), 10)
            rclpy.spin_once(node, timeout_sec=0.1)
        write_bag(args.out, records)
        print(f'recorded {len(records)} messages on {sorted(subscriptions)} into {args.out}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv=None) -> int:
    """Make, inspect, replay or record DexGrasp bags; ``--ros-args ...`` go to rclpy."""
    from rclpy.utilities import remove_ros_args
    full = [sys.argv[0] if sys.argv else 'dexgrasp_bag'] + list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog='dexgrasp_bag', description=__doc__.split('\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    make = commands.add_parser('make-example')
    make.add_argument('out', type=Path)
    info = commands.add_parser('info')
    info.add_argument('bag', type=Path)
    play = commands.add_parser('replay')
    play.add_argument('bag', type=Path)
    play.add_argument('--rate', type=float, default=1.0)
    play.add_argument('--wait-for-subscribers', type=float, default=10.0,
                      help='seconds to wait for a subscriber on every topic before playing anyway')
    record = commands.add_parser('record')
    record.add_argument('out', type=Path)
    record.add_argument('topics', nargs='+')
    record.add_argument('--duration', type=float, default=60.0)
    record.add_argument('--count', type=int, default=0, help='stop after this many messages (0: no limit)')
    args = parser.parse_args(remove_ros_args(full)[1:])
    args.ros_args = full
    handlers = {'make-example': _main_make_example, 'info': _main_info, 'replay': _main_replay,
                'record': _main_record}
    return handlers[args.command](args)


if __name__ == '__main__':
    sys.exit(main())
