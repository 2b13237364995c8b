r"""plan_client: how a robot stack consumes a plan -- an example client of the PlanFunctionalGrasp action.

It keeps the latest cloud of ``cloud_topic`` (default ``object_cloud``, SensorDataQoS, the camera topic the
graph reads), sends it with the ``affordance`` text to the ``plan_functional_grasp`` action, logs the stages
as feedback arrives, then logs the grasp in the cloud's frame the way an arm planner takes it (the fields of
``moveit_msgs/Grasp``): move the hand to ``pregrasp_pose`` with ``pregrasp_posture``, go straight along
``approach_direction`` for ``approach_distance_m`` to ``pose``, close to ``posture``::

    ros2 run dexgrasp_selector plan_client --ros-args -r __ns:=/dexgrasp -p affordance:=pour \
        -p hand:=allegro -p cloud_topic:=/camera/object_cloud

With ``once`` (default) it exits after one plan: code 0 when the plan succeeded, 1 when it did not.
"""
import sys

from dexgrasp_msgs.action import PlanFunctionalGrasp
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2


def _xyz(vector) -> str:
    return f'({vector.x:.3f}, {vector.y:.3f}, {vector.z:.3f})'


def describe_grasp(grasp) -> list:
    """Log lines of one arm-ready grasp, all in its frame."""
    frame = grasp.pose.header.frame_id
    pose, pregrasp = grasp.pose.pose, grasp.pregrasp_pose.pose
    return [
        f'{grasp.hand_name} grasp {grasp.id} in frame {frame!r} (score {grasp.quality.score:.3f}):',
        f'  1. pre-grasp: base link at {_xyz(pregrasp.position)} orientation (xyzw) '
        f'({pose.orientation.x:.3f}, {pose.orientation.y:.3f}, {pose.orientation.z:.3f}, '
        f'{pose.orientation.w:.3f}), joints opened to '
        f'[{", ".join(f"{p:.2f}" for p in grasp.pregrasp_posture.position)}]',
        f'  2. approach: {grasp.approach_distance_m * 100:.0f} cm straight along '
        f'{_xyz(grasp.approach_direction.vector)}',
        f'  3. grasp: base link at {_xyz(pose.position)}, close to '
        f'[{", ".join(f"{n}={p:.2f}" for n, p in zip(grasp.posture.name, grasp.posture.position))}]',
    ]


class PlanClient(Node):
    """Latest cloud in, one action goal out, the result logged."""

    def __init__(self):
        """Declare the parameters, subscribe to the cloud, make the action client."""
        super().__init__('plan_client')
        self.declare_parameter('affordance', 'pour')
        self.declare_parameter('hand', '')               # empty: the selector's default hand
        self.declare_parameter('num_candidates', 0)      # 0: the selector's default
        self.declare_parameter('cloud_topic', 'object_cloud')
        self.declare_parameter('once', True)
        self.finished, self.succeeded = False, False
        self._cloud, self._busy = None, False
        self._subscription = self.create_subscription(PointCloud2, self.get_parameter('cloud_topic').value,
                                                      self._on_cloud, qos_profile_sensor_data)
        self._action = ActionClient(self, PlanFunctionalGrasp, 'plan_functional_grasp')
        self.create_timer(0.5, self._send_when_ready)

    def _on_cloud(self, cloud: PointCloud2) -> None:
        self._cloud = cloud

    def _send_when_ready(self) -> None:
        if self._busy or self.finished:
            return
        if self._cloud is None:
            self.get_logger().info(f'waiting for a cloud on {self._subscription.topic_name}',
                                   throttle_duration_sec=5.0)
            return
        if not self._action.server_is_ready():
            action = self.resolve_service_name('plan_functional_grasp')
            self.get_logger().info(f'waiting for the action {action}', throttle_duration_sec=5.0)
            return
        self._busy = True
        goal = PlanFunctionalGrasp.Goal(cloud=self._cloud, affordance=self.get_parameter('affordance').value,
                                        hand=self.get_parameter('hand').value,
                                        num_candidates=self.get_parameter('num_candidates').value)
        points = self._cloud.width * self._cloud.height
        self.get_logger().info(f'planning {goal.affordance!r} on a cloud of {points} points in frame '
                               f'{self._cloud.header.frame_id!r}')
        sent = self._action.send_goal_async(goal, feedback_callback=self._on_feedback)
        sent.add_done_callback(self._on_accepted)

    def _on_feedback(self, message) -> None:
        feedback = message.feedback
        self.get_logger().info(f'{feedback.stage} ({feedback.progress * 100:.0f} %)')

    def _on_accepted(self, future) -> None:
        handle = future.result()
        if not handle.accepted:
            self.get_logger().error('the goal was rejected')
            self._busy = False
            return
        handle.get_result_async().add_done_callback(self._on_result)

    def _on_result(self, future) -> None:
        result = future.result().result
        if result.success:
            for line in [result.message] + describe_grasp(result.best_grasp):
                self.get_logger().info(line)
        else:
            self.get_logger().error(f'plan failed: {result.message}')
        self.succeeded = result.success
        self.finished = bool(self.get_parameter('once').value)
        self._busy = False


def main(args=None) -> int:
    """Plan once (or on every cloud with ``-p once:=false``) and log the result."""
    rclpy.init(args=args if args is not None else sys.argv)
    node = PlanClient()
    try:
        while rclpy.ok() and not node.finished:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if node.succeeded else 1


if __name__ == '__main__':
    sys.exit(main())
