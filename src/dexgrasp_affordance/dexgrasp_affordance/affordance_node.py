"""ROS 2 node: open-vocabulary affordance segmentation of object clouds.

Names are relative to the node's namespace (the launch file puts it in ``/dexgrasp``).
Service ``segment_affordance`` (dexgrasp_msgs/SegmentAffordance): a cloud and a text in,
an AffordanceMap (x, y, z, score) out, stamped in the request cloud's frame.

Topic mode: clouds on the ``cloud_topic`` parameter (default ``object_cloud``, the camera cloud every node
shares; sensor-data QoS) are segmented for the last text received on ``~/text`` (std_msgs/String, reliable,
latched) and the map goes out on ``~/map`` (reliable, depth 1, transient local); every outcome on
``~/status``.

The node only converts messages and calls ``AffordanceSegmenter``; bad input is answered with
success=false (service) or a warning (topics) and the node keeps serving. A bad parameter at start-up ends
the process with one line naming it (``dexgrasp_hands.ros_node``).
"""
import sys
import threading

from dexgrasp_hands.cloud_msgs import CloudCheck, CloudError, cloud_to_xyz, viewpoint_of
from dexgrasp_hands.ros_node import CLOUD_TOPIC, RESULT_QOS, run_node, StartupParameterError, STATUS_TOPIC
from dexgrasp_msgs.msg import AffordanceMap
from dexgrasp_msgs.srv import SegmentAffordance
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from .maps import task_map_message
from .segmenter import DEFAULT_ROTATIONS, MAX_ROTATIONS, TEXT_MODES, AffordanceSegmenter, SegmentationError
from .tasks import DEFAULT_MIN_LABEL_SIMILARITY, DEFAULT_MIN_TASK_SIMILARITY, TaskMatch, TaskRefused

CLOUD_CHECK = CloudCheck()      # the limits every node shares (dexgrasp_hands.cloud_msgs)
NODE_NAME = 'affordance_node'
SERVICE = 'segment_affordance'
TEXT_TOPIC = '~/text'
MAP_TOPIC = '~/map'


class TextRefused(ValueError):
    """A text that cannot be segmented (empty, or matching no trained affordance well)."""


class AffordanceNode(Node):
    """Serves affordance maps for (cloud, text) pairs from an OpenAD-style checkpoint."""

    def __init__(self):
        """Declare parameters, load the checkpoint, open the service and the topics."""
        super().__init__(NODE_NAME)
        self._declare_parameters()
        self._lock = threading.Lock()  # one inference at a time; parameter swaps wait for it
        for name in ('device', 'text_mode'):   # start-up values go through the check of a later param set
            refusal = self._refusal({name: self.get_parameter(name).value})
            if refusal:
                raise StartupParameterError(name, refusal)
        try:
            self.segmenter = self._load_segmenter(self.get_parameter('checkpoint').value,
                                                  self.get_parameter('device').value,
                                                  self.get_parameter('cloud_size').value,
                                                  self.get_parameter('rotations').value)
        except Exception as error:
            checkpoint = self.get_parameter('checkpoint').value
            raise StartupParameterError('checkpoint', f'cannot load {checkpoint!r}: {error}') from error
        self.add_on_set_parameters_callback(self._on_set_parameters)
        work = MutuallyExclusiveCallbackGroup()
        self._service = self.create_service(SegmentAffordance, SERVICE, self._on_segment, callback_group=work)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._text_subscription = self.create_subscription(String, TEXT_TOPIC, self._on_text, latched)
        self._cloud_subscription = self.create_subscription(
            PointCloud2, self.get_parameter('cloud_topic').value, self._on_cloud, qos_profile_sensor_data,
            callback_group=work)
        self.map_publisher = self.create_publisher(AffordanceMap, MAP_TOPIC, RESULT_QOS)
        self._status = self.create_publisher(String, STATUS_TOPIC, RESULT_QOS)
        self.topic_text = ''
        self.get_logger().info(f'serving {self.resolve_service_name(self._service.srv_name)} with '
                               f'{self.segmenter.checkpoint} on {self.segmenter.device}, '
                               f'{self.segmenter.cloud_size} points, {self.segmenter.rotations} rotation(s); '
                               'topic mode '
                               f'{self._cloud_subscription.topic_name} + {self._text_subscription.topic_name}'
                               f' -> {self.map_publisher.topic_name} (outcomes on {self._status.topic_name})')

    def _declare_parameters(self):
        self.declare_parameter('checkpoint', '', ParameterDescriptor(
            description='OpenAD checkpoint (.pt); empty = the one shipped in share/dexgrasp_affordance'))
        self.declare_parameter('threshold', 0.5, ParameterDescriptor(
            description='score at or above which a point belongs to the affordance region',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)]))
        self.declare_parameter('cloud_size', 1024, ParameterDescriptor(
            description='points the network sees (the cloud is resampled to this; every point gets a score)',
            integer_range=[IntegerRange(from_value=64, to_value=16384)]))
        self.declare_parameter('rotations', DEFAULT_ROTATIONS, ParameterDescriptor(
            description='the network scores the cloud in this many fixed orientations and averages them '
                        '(1: once; each more costs one more network pass)',
            integer_range=[IntegerRange(from_value=1, to_value=MAX_ROTATIONS)]))
        self.declare_parameter('device', 'cpu', ParameterDescriptor(
            description="torch device for the network: 'cpu', 'cuda' or 'cuda:N'"))
        self.declare_parameter('text_mode', 'nearest', ParameterDescriptor(
            description="'nearest': the closest training label is segmented; 'open': the text's own "
                        'embedding competes with the other labels (OpenAD open vocabulary)'))
        self.declare_parameter('min_task_similarity', DEFAULT_MIN_TASK_SIMILARITY, ParameterDescriptor(
            description='a text is understood as the task (tasks.toml) with the most similar phrasing '
                        'when the cosine similarity reaches this',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)]))
        self.declare_parameter('min_text_similarity', DEFAULT_MIN_LABEL_SIMILARITY, ParameterDescriptor(
            description='a text closer to a bare training label than to any task is taken as that label '
                        'when its similarity reaches this; texts matching neither are refused',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)]))
        self.declare_parameter('single_view', False, ParameterDescriptor(
            description='the cloud is one depth view in its camera frame: the frame origin is the viewpoint '
                        '(the normals a normals-reading network gets face it)'))
        self.declare_parameter('cloud_topic', CLOUD_TOPIC, ParameterDescriptor(
            description='object cloud input of topic mode (SensorDataQoS); relative names resolve in the '
                        'node namespace; read at start', read_only=True))

    def _load_segmenter(self, checkpoint: str, device: str, cloud_size: int,
                        rotations: int) -> AffordanceSegmenter:
        return AffordanceSegmenter(checkpoint or None, device=device, cloud_size=cloud_size,
                                   rotations=rotations)

    def _refusal(self, values: dict) -> str | None:
        """Why these new values of device/text_mode are refused (saying what is accepted), or None."""
        device = values.get('device', self.get_parameter('device').value)
        if not (device == 'cpu' or device == 'cuda' or device.startswith('cuda:')):
            return f"device {device!r}: expected 'cpu', 'cuda' or 'cuda:N'"
        if device.startswith('cuda'):
            import torch
            if not torch.cuda.is_available():
                return f'device {device!r}: no CUDA GPU visible; expected cpu'
        if values.get('text_mode', TEXT_MODES[0]) not in TEXT_MODES:
            return f"text_mode {values['text_mode']!r}: expected one of {TEXT_MODES}"
        return None

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = {p.name: p.value for p in parameters}
        device = values.get('device', self.get_parameter('device').value)
        refusal = self._refusal(values)
        if refusal:
            return SetParametersResult(successful=False, reason=refusal)
        if not {'checkpoint', 'device', 'cloud_size', 'rotations'} & values.keys():
            return SetParametersResult(successful=True)
        checkpoint = values.get('checkpoint', self.get_parameter('checkpoint').value)
        cloud_size = values.get('cloud_size', self.get_parameter('cloud_size').value)
        rotations = values.get('rotations', self.get_parameter('rotations').value)
        try:
            segmenter = self._load_segmenter(checkpoint, device, cloud_size, rotations)
        except Exception as error:  # refuse the value, keep the old model
            return SetParametersResult(successful=False,
                                       reason=f'cannot load checkpoint {checkpoint!r}: {error}')
        with self._lock:
            self.segmenter = segmenter
        return SetParametersResult(successful=True)

    def _check_text(self, text: str) -> TaskMatch:
        """Return the task ``text`` means or raise TextRefused naming the nearest tasks and labels."""
        resolver = self.segmenter.resolver(self.get_parameter('min_task_similarity').value,
                                           self.get_parameter('min_text_similarity').value)
        try:
            return resolver.resolve(text)
        except TaskRefused as error:
            raise TextRefused(str(error)) from error

    def _affordance_map(self, cloud: PointCloud2, text: str) -> tuple:
        """Segment one cloud for one task text; return (AffordanceMap, note) or raise a refusal."""
        points = cloud_to_xyz(cloud, CLOUD_CHECK)
        with self._lock:
            task = self._check_text(text)
            threshold = float(self.get_parameter('threshold').value)
            mode = self.get_parameter('text_mode').value
            viewpoint = viewpoint_of(self.get_parameter('single_view').value)
            result = self.segmenter.segment_task(points, text, threshold, mode, task, viewpoint=viewpoint)
        message = task_map_message(result, points, cloud.header, text)
        note = (f'{task.describe()}; {int(result.hold_region.sum())} hold and '
                f'{int(result.free_region.sum())} free of {len(points)} points')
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
        self.get_logger().info(f'topic mode: segmenting clouds on {self._cloud_subscription.topic_name} '
                               f'for {message.data!r}')

    def _on_cloud(self, cloud: PointCloud2):
        if not self.topic_text.strip():
            self.get_logger().warning(f'cloud received on {self._cloud_subscription.topic_name} but no text '
                                      f'yet on {self._text_subscription.topic_name}',
                                      throttle_duration_sec=5.0)
            return
        try:
            affordance_map, note = self._affordance_map(cloud, self.topic_text)
        except (CloudError, SegmentationError, TextRefused) as error:
            self.get_logger().warning(f'cloud skipped: {error}', throttle_duration_sec=2.0)
            self._status.publish(String(data=f'{self.topic_text!r} refused: {error}'))
            return
        except Exception as error:  # keep serving the next cloud
            text = f'cloud skipped: internal error: {type(error).__name__}: {error}'
            self.get_logger().error(text)
            self._status.publish(String(data=f'{self.topic_text!r} refused: {text}'))
            return
        self.map_publisher.publish(affordance_map)
        self._status.publish(String(data=f'{self.topic_text!r}: {note}'))


def main(args=None):
    """Run the node until SIGINT/SIGTERM (see dexgrasp_hands.ros_node for start-up and shutdown)."""
    sys.exit(run_node(AffordanceNode, num_threads=2, args=args))


if __name__ == '__main__':
    main()
