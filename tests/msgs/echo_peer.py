"""A second process for the interface round-trip test: echoes topics, answers services and the action.

Every message type T is echoed from ``roundtrip/T/in`` to ``roundtrip/T/out``; every service answers
with a fully filled response; the action sends one filled feedback and a filled result.
"""
import sys

import rclpy
from rclpy.action import ActionServer
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from message_fill import filled
from roundtrip_types import ACTION, MESSAGE_TYPES, SERVICES


class EchoPeer(Node):
    """Echo every DexGrasp interface back to the test process."""

    def __init__(self):
        super().__init__('dexgrasp_roundtrip_peer')
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._keep = []
        for name, message_type in MESSAGE_TYPES.items():
            publisher = self.create_publisher(message_type, f'roundtrip/{name}/out', qos)
            self._keep.append(self.create_subscription(
                message_type, f'roundtrip/{name}/in', lambda msg, pub=publisher: pub.publish(msg), qos))
        for name, service_type in SERVICES.items():
            self._keep.append(self.create_service(
                service_type, f'roundtrip/{name}', lambda request, response: filled(response)))
        self._action = ActionServer(self, ACTION, 'roundtrip/plan_functional_grasp', self._execute)

    def _execute(self, goal_handle):
        goal_handle.publish_feedback(filled(ACTION.Feedback()))
        goal_handle.succeed()
        return filled(ACTION.Result())


def main():
    rclpy.init(args=sys.argv)
    node = EchoPeer()
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    print('ready', flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
