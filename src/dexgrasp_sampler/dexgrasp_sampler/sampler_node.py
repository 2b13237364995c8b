"""sampler_node: MultiHandDiffuser behind the ``SampleGrasps`` service and a topic mode.

Names are relative to the node's namespace (``ros2 launch dexgrasp_selector dexgrasp.launch.py`` puts it in
``/dexgrasp``). Service ``sample_grasps`` (dexgrasp_msgs/SampleGrasps). Topic mode: object clouds on the
``cloud_topic`` parameter (default ``object_cloud``, sensor QoS) -> GraspArray on ``sampled_grasps``
(reliable, depth 1, transient local), every outcome on ``~/status``. Grasps come back in the cloud's frame,
stamped with its header. Bad requests get ``success = false`` and a message; the node keeps serving. A bad
parameter at start-up ends the process with one line naming it (``dexgrasp_hands.ros_node``).
"""
import sys
import time

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.qos import qos_profile_sensor_data

from dexgrasp_hands.cloud_msgs import cloud_to_xyz, CloudCheck, CloudError
from dexgrasp_hands.grasp_msgs import grasp_set_to_msg
from dexgrasp_hands.hand_specs import HAND_NAMES, hand_spec
from dexgrasp_hands.ros_node import (
    check_startup_parameters, CLOUD_TOPIC, RESULT_QOS, run_node, StartupParameterError, STATUS_TOPIC)
from dexgrasp_msgs.msg import GraspArray
from dexgrasp_msgs.srv import SampleGrasps
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from .guidance import DEFAULT_GUIDANCE, GUIDANCE_MODES, GuidanceConfig, GuidanceConfigError
from .policy import SAMPLER_KINDS
from .sampler import default_checkpoint, GraspSampler, MAX_GRASPS, SampleRequestError

NODE_NAME = 'sampler_node'
SERVICE = 'sample_grasps'
GRASPS_TOPIC = 'sampled_grasps'


def _descriptor(text: str, kind: int, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, type=kind, read_only=read_only)


class SamplerNode(Node):
    """Converts clouds to arrays, calls GraspSampler, converts grasps back."""

    def __init__(self):
        """Declare parameters, load the checkpoint, create the service and topics."""
        super().__init__(NODE_NAME)
        P = ParameterType
        self.declare_parameter('checkpoint', str(default_checkpoint()),
                               _descriptor('MultiHandDiffuser checkpoint (.pt); read at start',
                                           P.PARAMETER_STRING, read_only=True))
        self.declare_parameter('device', 'cpu', _descriptor("torch device ('cpu', 'cuda'); read at start",
                                                            P.PARAMETER_STRING, read_only=True))
        self.declare_parameter('hand', 'allegro', _descriptor(f'default hand, one of {list(HAND_NAMES)}',
                                                              P.PARAMETER_STRING))
        self.declare_parameter('num_grasps', 16, _descriptor(f'default grasps per request, 1..{MAX_GRASPS}',
                                                             P.PARAMETER_INTEGER))
        self.declare_parameter('steps', 10, _descriptor('DDIM steps (sampler ddim)', P.PARAMETER_INTEGER))
        self.declare_parameter('sampler', 'ddim',
                               _descriptor(f'one of {list(SAMPLER_KINDS)}', P.PARAMETER_STRING))
        self.declare_parameter('seed', -1,
                               _descriptor('seed for topic mode; negative: random', P.PARAMETER_INTEGER))
        self.declare_parameter('cloud_size', 0,
                               _descriptor('points kept (FPS) from the input cloud, 64..8192; '
                                           "0: the checkpoint's training size", P.PARAMETER_INTEGER))
        self.declare_parameter('guidance', DEFAULT_GUIDANCE.mode,
                               _descriptor(f'collision guidance, one of {list(GUIDANCE_MODES)} (none: the '
                                           'unguided sampler; guided modes need sampler ddim)',
                                           P.PARAMETER_STRING))
        self.declare_parameter('guidance_steps', DEFAULT_GUIDANCE.last_steps,
                               _descriptor('guided modes: the last K DDIM steps are guided, K >= 1',
                                           P.PARAMETER_INTEGER))
        self.declare_parameter('guidance_scale', DEFAULT_GUIDANCE.scale,
                               _descriptor('guided modes: fraction of the penetration step per guided DDIM '
                                           'step, (0, 2]', P.PARAMETER_DOUBLE))
        self.declare_parameter('cloud_topic', CLOUD_TOPIC,
                               _descriptor('object cloud input of topic mode (SensorDataQoS); relative names '
                                           'resolve in the node namespace; read at start',
                                           P.PARAMETER_STRING, read_only=True))
        try:
            self.sampler = GraspSampler(self.get_parameter('checkpoint').value,
                                        self.get_parameter('device').value)
        except Exception as error:  # a bad path or device is a start-up refusal, not a traceback
            checkpoint, device = self.get_parameter('checkpoint').value, self.get_parameter('device').value
            raise StartupParameterError('checkpoint', f'cannot load {checkpoint!r} on device {device!r}: '
                                        f'{error}') from error
        check_startup_parameters(self, self._on_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        group = MutuallyExclusiveCallbackGroup()        # one sampling at a time: the CPU is the limit
        self.service = self.create_service(SampleGrasps, SERVICE, self._on_sample, callback_group=group)
        self.publisher = self.create_publisher(GraspArray, GRASPS_TOPIC, RESULT_QOS)
        self._status = self.create_publisher(String, STATUS_TOPIC, RESULT_QOS)
        self.subscription = self.create_subscription(PointCloud2, self.get_parameter('cloud_topic').value,
                                                     self._on_cloud, qos_profile_sensor_data,
                                                     callback_group=group)
        self.get_logger().info(f'ready: {self.resolve_service_name(self.service.srv_name)}, '
                               f'{self.subscription.topic_name} -> '
                               f'{self.publisher.topic_name} (outcomes on {self._status.topic_name}); '
                               f'checkpoint {self.sampler.checkpoint} (hands {self.sampler.hands})')

    def _guidance(self, changes: dict | None = None) -> GuidanceConfig:
        """Return the GuidanceConfig of the guidance parameters, with ``changes`` (name -> value) applied."""
        names = ('guidance', 'guidance_steps', 'guidance_scale')
        values = {name: self.get_parameter(name).value for name in names}
        values.update(changes or {})
        return GuidanceConfig(**{**DEFAULT_GUIDANCE.as_dict(), 'mode': values['guidance'],
                                 'last_steps': values['guidance_steps'], 'scale': values['guidance_scale']})

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        watched = ('guidance', 'guidance_steps', 'guidance_scale', 'sampler')
        changes = {p.name: p.value for p in parameters if p.name in watched}
        if changes:
            try:
                guidance = self._guidance({k: v for k, v in changes.items() if k != 'sampler'})
            except GuidanceConfigError as error:
                return SetParametersResult(successful=False, reason=str(error))
            sampler = changes.get('sampler', self.get_parameter('sampler').value)
            if guidance.guides_steps and sampler != 'ddim':
                return SetParametersResult(successful=False, reason=(
                    f"guidance {guidance.mode!r} guides DDIM steps; it needs sampler 'ddim', not "
                    f"{sampler!r} (use guidance 'refine' or 'none')"))
        for parameter in parameters:
            value = parameter.value
            reason = None
            if parameter.name == 'hand':
                try:
                    self.sampler.check_request(value, 1, 'ddpm', 1)
                except SampleRequestError as error:
                    reason = str(error)
            elif parameter.name == 'num_grasps' and not 1 <= value <= MAX_GRASPS:
                reason = f'num_grasps must be 1..{MAX_GRASPS}, got {value}'
            elif parameter.name == 'steps' and not 1 <= value <= self.sampler.config.diffusion.n_steps:
                reason = f'steps must be 1..{self.sampler.config.diffusion.n_steps}, got {value}'
            elif parameter.name == 'sampler' and value not in SAMPLER_KINDS:
                reason = f'sampler must be one of {list(SAMPLER_KINDS)}, got {value!r}'
            elif parameter.name == 'cloud_size' and value != 0 and not 64 <= value <= 8192:
                reason = f'cloud_size must be 0 or 64..8192, got {value}'
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _sample(self, cloud: PointCloud2, hand: str, num_grasps: int, seed: int, request_id: str):
        points = cloud_to_xyz(cloud, CloudCheck())      # the limits every node shares (dexgrasp_hands)
        result = self.sampler.sample(points, hand, num_grasps, self.get_parameter('sampler').value,
                                     self.get_parameter('steps').value, seed, frame_id=cloud.header.frame_id,
                                     cloud_size=self.get_parameter('cloud_size').value or None,
                                     guidance=self._guidance())
        class_id = hand_spec(result.grasps.hand).class_id
        model = self.sampler.policy.hand_clouds.model(class_id)
        return grasp_set_to_msg(result.grasps, model.joint_names, cloud.header, request_id,
                                result.pregrasp_theta, hand_model=model)    # with the approach for an arm

    def _on_sample(self, request, response):
        started = time.perf_counter()
        hand = request.hand or self.get_parameter('hand').value
        num_grasps = request.num_grasps or self.get_parameter('num_grasps').value
        try:
            response.grasps = self._sample(request.cloud, hand, num_grasps, request.seed, request.request_id)
            response.success = True
            response.message = f'{len(response.grasps.grasps)} {hand} grasps'
        except (CloudError, SampleRequestError) as error:
            response.success = False
            response.message = str(error)
            response.grasps = GraspArray(header=request.cloud.header, request_id=request.request_id)
            self.get_logger().warning(f'request {request.request_id!r} refused: {error}')
        except Exception as error:  # no request may take the node down: answer and log it
            response.success = False
            response.message = f'internal error: {type(error).__name__}: {error}'
            response.grasps = GraspArray(header=request.cloud.header, request_id=request.request_id)
            self.get_logger().error(f'request {request.request_id!r}: {response.message}')
        response.elapsed_s = time.perf_counter() - started
        return response

    def _on_cloud(self, cloud: PointCloud2) -> None:
        try:
            grasps = self._sample(cloud, self.get_parameter('hand').value,
                                  self.get_parameter('num_grasps').value,
                                  self.get_parameter('seed').value, '')
        except Exception as error:  # CloudError, SampleRequestError or a bug: the node keeps serving
            text = f'cloud on {self.subscription.topic_name} refused: {error}'
            self.get_logger().warning(text)
            self._status.publish(String(data=text))
            return
        self.publisher.publish(grasps)
        self._status.publish(String(data=f'{len(grasps.grasps)} {self.get_parameter("hand").value} grasps '
                                         f'for the cloud in {cloud.header.frame_id!r} on '
                                         f'{self.publisher.topic_name}'))


def main(args=None) -> None:
    """Spin the node until SIGINT/SIGTERM (see dexgrasp_hands.ros_node for start-up and shutdown)."""
    sys.exit(run_node(SamplerNode, args=args))


if __name__ == '__main__':
    main()
