"""ROS 2 node: open-vocabulary affordance segmentation of object clouds.

Service ``dexgrasp/segment_affordance`` (dexgrasp_msgs/SegmentAffordance): a cloud and a text in,
an AffordanceMap (x, y, z, score) out, stamped in the request cloud's frame.

Topic mode: ``dexgrasp/affordance/cloud`` (sensor_msgs/PointCloud2, sensor-data QoS) is segmented
for the last text received on ``dexgrasp/affordance/text`` (std_msgs/String, reliable, latched)
and the map goes out on ``dexgrasp/affordance/map`` (reliable).

The node only converts messages and calls ``AffordanceSegmenter``; bad input is answered with
success=false (service) or a warning (topics) and the node keeps serving.
"""
import threading

import rclpy
from dexgrasp_hands.cloud_msgs import CloudCheck, CloudError, cloud_to_xyz, xyz_to_cloud
from dexgrasp_msgs.msg import AffordanceMap
from dexgrasp_msgs.srv import SegmentAffordance
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from .segmenter import TEXT_MODES, AffordanceSegmenter, SegmentationError

CLOUD_CHECK = CloudCheck()      # the limits every node shares (dexgrasp_hands.cloud_msgs)


class TextRefused(ValueError):
    """A text that cannot be segmented (empty, or matching no trained affordance well)."""


class AffordanceNode(Node):
    """Serves affordance maps for (cloud, text) pairs from an OpenAD-style checkpoint."""

    def __init__(self):
        """Declare parameters, load the checkpoint, open the service and the topics."""
        super().__init__('affordance_node')
        self._declare_parameters()
        self._lock = threading.Lock()  # one inference at a time; parameter swaps wait for it
        self.segmenter = self._load_segmenter(self.get_parameter('checkpoint').value,
                                              self.get_parameter('device').value,
                                              self.get_parameter('cloud_size').value)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        work = MutuallyExclusiveCallbackGroup()
        self.create_service(SegmentAffordance, 'dexgrasp/segment_affordance', self._on_segment,
                            callback_group=work)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, 'dexgrasp/affordance/text', self._on_text, latched)
        self.create_subscription(PointCloud2, 'dexgrasp/affordance/cloud', self._on_cloud,
                                 qos_profile_sensor_data, callback_group=work)
        results = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.map_publisher = self.create_publisher(AffordanceMap, 'dexgrasp/affordance/map', results)
        self.topic_text = ''
        self.get_logger().info(f'serving dexgrasp/segment_affordance with {self.segmenter.checkpoint} '
                               f'on {self.segmenter.device}, {self.segmenter.cloud_size} points')

    def _declare_parameters(self):
        self.declare_parameter('checkpoint', '', ParameterDescriptor(
            description='OpenAD checkpoint (.pt); empty = the one shipped in share/dexgrasp_affordance'))
        self.declare_parameter('threshold', 0.5, ParameterDescriptor(
            description='score at or above which a point belongs to the affordance region',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)]))
        self.declare_parameter('cloud_size', 1024, ParameterDescriptor(
            description='points the network sees (the cloud is resampled to this; every point gets a score)',
            integer_range=[IntegerRange(from_value=64, to_value=16384)]))
        self.declare_parameter('device', 'cpu', ParameterDescriptor(
            description="torch device for the network: 'cpu', 'cuda' or 'cuda:N'"))
        self.declare_parameter('text_mode', 'nearest', ParameterDescriptor(
            description="'nearest': the closest training label is segmented; 'open': the text's own "
                        'embedding competes with the other labels (OpenAD open vocabulary)'))
        self.declare_parameter('min_text_similarity', 0.35, ParameterDescriptor(
            description='texts whose best cosine similarity to a trained affordance is lower are refused',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)]))

    def _load_segmenter(self, checkpoint: str, device: str, cloud_size: int) -> AffordanceSegmenter:
        return AffordanceSegmenter(checkpoint or None, device=device, cloud_size=cloud_size)

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = {p.name: p.value for p in parameters}
        device = values.get('device', self.get_parameter('device').value)
        if not (device == 'cpu' or device == 'cuda' or device.startswith('cuda:')):
            return SetParametersResult(successful=False,
                                       reason=f"device {device!r}: expected 'cpu', 'cuda' or 'cuda:N'")
        if device.startswith('cuda'):
            import torch
            if not torch.cuda.is_available():
                return SetParametersResult(successful=False, reason=f'device {device!r}: no CUDA GPU visible')
        if values.get('text_mode', TEXT_MODES[0]) not in TEXT_MODES:
            reason = f"text_mode {values['text_mode']!r}: expected one of {TEXT_MODES}"
            return SetParametersResult(successful=False, reason=reason)
        if not {'checkpoint', 'device', 'cloud_size'} & values.keys():
            return SetParametersResult(successful=True)
        checkpoint = values.get('checkpoint', self.get_parameter('checkpoint').value)
        cloud_size = values.get('cloud_size', self.get_parameter('cloud_size').value)
        try:
            segmenter = self._load_segmenter(checkpoint, device, cloud_size)
        except Exception as error:  # refuse the value, keep the old model
            return SetParametersResult(successful=False,
                                       reason=f'cannot load checkpoint {checkpoint!r}: {error}')
        with self._lock:
            self.segmenter = segmenter
        return SetParametersResult(successful=True)

    def _check_text(self, text: str):
        """Return the label match of ``text`` or raise TextRefused saying why."""
        text = (text or '').strip()
        if not text:
            raise TextRefused('text is empty; give an affordance such as "grasp", "pour" or "cut"')
        match = self.segmenter.match(text)
        minimum = self.get_parameter('min_text_similarity').value
        if match.best_similarity < minimum:
            nearest = ', '.join(f'{label} ({similarity:.2f})'
                                for label, similarity in zip(match.labels, match.similarities))
            raise TextRefused(f'text {text!r} matches no trained affordance well: best {nearest}; '
                              f'need a cosine similarity of at least {minimum:.2f}')
        return match

    def _affordance_map(self, cloud: PointCloud2, text: str) -> tuple:
        """Segment one cloud for one text; return (AffordanceMap, note) or raise a refusal."""
        points = cloud_to_xyz(cloud, CLOUD_CHECK)
        with self._lock:
            self._check_text(text)
            threshold = float(self.get_parameter('threshold').value)
            result = self.segmenter.segment(points, text, threshold, self.get_parameter('text_mode').value)
        message = AffordanceMap()
        message.header = cloud.header
        message.label = text
        message.cloud = xyz_to_cloud(points, cloud.header, extra_fields={'score': result.scores})
        message.threshold = threshold
        message.nearest_labels = list(result.match.labels)
        message.nearest_similarities = [float(s) for s in result.match.similarities]
        note = (f'{int(result.region.sum())} of {len(points)} points score >= {threshold:.2f} for {text!r} '
                f'(nearest trained affordance {result.match.best_label}, similarity '
                f'{result.match.best_similarity:.2f})')
        return message, note

    def _on_segment(self, request, response):
        try:
            response.map, response.message = self._affordance_map(request.cloud, request.text)
            response.success = True
        except (CloudError, SegmentationError, TextRefused) as error:
            response.success, response.message = False, str(error)
            self.get_logger().warning(f'segment_affordance refused: {error}')
        except Exception as error:  # never let one request take the node down
            response.success, response.message = False, f'internal error: {type(error).__name__}: {error}'
            self.get_logger().error(response.message)
        return response

    def _on_text(self, message: String):
        self.topic_text = message.data
        self.get_logger().info(f'topic mode: segmenting clouds for {message.data!r}')

    def _on_cloud(self, cloud: PointCloud2):
        if not self.topic_text.strip():
            self.get_logger().warning('cloud received but no text yet on dexgrasp/affordance/text',
                                      throttle_duration_sec=5.0)
            return
        try:
            affordance_map, _ = self._affordance_map(cloud, self.topic_text)
        except (CloudError, SegmentationError, TextRefused) as error:
            self.get_logger().warning(f'cloud skipped: {error}', throttle_duration_sec=2.0)
            return
        except Exception as error:  # keep serving the next cloud
            self.get_logger().error(f'cloud skipped: internal error: {type(error).__name__}: {error}')
            return
        self.map_publisher.publish(affordance_map)


def main(args=None):
    """Run the node until Ctrl-C or shutdown (ros2/demos pattern)."""
    rclpy.init(args=args)
    node = None
    try:
        node = AffordanceNode()
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
