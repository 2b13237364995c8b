"""physics_node: the Physics Discriminator over ROS 2 -- a thin node over PhysicsValidator.

Names are relative to the node's namespace (the launch file puts it in ``/dexgrasp``). Service
``validate_grasps`` (dexgrasp_msgs/ValidateGrasps), and a topic mode: the latest object cloud from the
``cloud_topic`` parameter (default ``object_cloud``, PointCloud2) is used to validate every GraspArray
arriving on ``grasp_candidates``; the result goes to ``validated_grasps`` (valid ones flagged, quality
filled; depth 1, transient local). Bad input is answered with success=false and a message; in topic mode
the outcome of every batch, refusals included, goes to ``~/status`` (String, naming the request id) and a
refusal also to /rosout.
The node keeps serving. A bad parameter at start-up ends the process with one line naming it; SIGINT/SIGTERM
stop it and its worker processes cleanly (``dexgrasp_hands.ros_node``).
"""
import collections
import math
import sys
import threading
import time

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
import torch
import trimesh

from dexgrasp_hands.cloud_msgs import cloud_to_xyz, CloudCheck, CloudError, viewpoint_of
from dexgrasp_hands.grasp_msgs import grasp_set_to_msg, GraspMessageError, msg_to_grasp_set
from dexgrasp_hands.hand_specs import hand_spec, UnknownHand
from dexgrasp_hands.ros_node import (
    cancel_topic, CANCEL_QOS, CLOUD_TOPIC, RESULT_QOS, run_node, StartupParameterError, STATUS_TOPIC)
from dexgrasp_msgs.msg import GraspArray
from dexgrasp_msgs.srv import ValidateGrasps

from .cloud_models import COLLISION_MODELS, DEFAULT_COLLISION_MODEL
from .collision import DecompositionError
from .params import ParameterError, PhysicsParams, PROTOCOL_ACCELERATION
from .reconstruction import ReconstructionError
from .validator import (check_mesh_near_cloud, DEFAULT_OBJECT_CACHE_SIZE, GraspInputError, PhysicsValidator,
                        ValidationStopped)

NODE_NAME = 'physics_node'
SERVICE = 'validate_grasps'
CANDIDATES_TOPIC = 'grasp_candidates'
VALIDATED_TOPIC = 'validated_grasps'
INPUT_ERRORS = (CloudError, GraspMessageError, UnknownHand, GraspInputError, ReconstructionError,
                DecompositionError, ParameterError)
SHUTTING_DOWN = f'{NODE_NAME} is shutting down; the validation was not finished'


class BadRequest(ValueError):
    """A request the node refuses, with the reason for the caller."""


class CancelledCalls:
    """The call ids callers cancelled: the latest MAX_CANCELLED, so a stream of cancels cannot grow it."""

    MAX_CANCELLED = 1024

    def __init__(self):
        """Start empty."""
        self._ids = collections.OrderedDict()
        self._lock = threading.Lock()

    def add(self, call_id: str) -> None:
        """Remember one cancelled id (an empty one means nothing)."""
        if not call_id:
            return
        with self._lock:
            self._ids[call_id] = None
            while len(self._ids) > self.MAX_CANCELLED:
                self._ids.popitem(last=False)

    def __contains__(self, call_id: str) -> bool:
        """Whether the caller cancelled this call."""
        with self._lock:
            return call_id in self._ids


def _mesh_from_msg(mesh_msg) -> trimesh.Trimesh | None:
    if not mesh_msg.vertices and not mesh_msg.triangles:
        return None
    vertices = np.array([[v.x, v.y, v.z] for v in mesh_msg.vertices], dtype=np.float64).reshape(-1, 3)
    faces = np.array([list(t.vertex_indices) for t in mesh_msg.triangles], dtype=np.int64).reshape(-1, 3)
    if len(faces) and (faces.max() >= len(vertices)):
        raise BadRequest(f'mesh triangle uses vertex {int(faces.max())}; the mesh has {len(vertices)} '
                         'vertices')
    return trimesh.Trimesh(vertices, faces, process=True)


class PhysicsNode(Node):
    """Validates grasps in MuJoCo on request (service) or as they stream in (topics)."""

    def __init__(self):
        """Declare the parameters, build the validator, open the service and topics."""
        super().__init__(NODE_NAME)
        self._defaults = {}
        self._declare('protocol', 'paper', 'test acceleration: paper (0.5 m/s^2) or strict (9.81 m/s^2)')
        self._declare('threshold_m', 0.02, 'the grasp fails if the object moves more than this (m)')
        self._declare('refinement', True, 'contact-aware refinement before the test (paper Sec. 3.3)')
        self._declare('substeps', PhysicsParams().solver.substeps,
                      'physics steps per 1/60 s control step (more: finer timestep, slower)')
        self._declare('workers', 0, 'simulation worker processes; 0 = one per CPU core')
        self._declare('cache_dir', '', 'where convex decompositions are cached; empty = ~/.cache/dexgrasp')
        self._declare('object_cache_size', DEFAULT_OBJECT_CACHE_SIZE, 'prepared objects (reconstruction and '
                      'convex pieces) kept in memory by content; the least recently used go first; 0: none')
        self._declare('collision_model', DEFAULT_COLLISION_MODEL, 'how an object cloud becomes a collision '
                      f'model: {", ".join(COLLISION_MODELS)} (dexgrasp_physics README)')
        self._declare('single_view', False, 'the cloud is one depth view in its camera frame: the frame '
                      'origin is the viewpoint and the unseen side is completed')
        self.declare_parameter('cloud_topic', CLOUD_TOPIC, ParameterDescriptor(
            description='object cloud input of topic mode (SensorDataQoS); relative names resolve in the '
                        'node namespace; read at start', type=ParameterType.PARAMETER_STRING, read_only=True))
        for name, value in self._current().items():      # each start-up value alone: a refusal names it
            refusal = self._refusal({**self._defaults, name: value})
            if refusal:
                raise StartupParameterError(name, refusal)
        self._validator = self._make_validator(self._current())
        self._closing = threading.Event()     # set by close(): a validation in flight answers "shutting down"
        self.add_on_set_parameters_callback(self._on_set_parameters)
        work = MutuallyExclusiveCallbackGroup()        # one validation at a time: they share the workers
        self._service = self.create_service(ValidateGrasps, SERVICE, self._on_validate, callback_group=work)
        # A caller that gave up (timed out, cancelled) names its call here; delivered while a validation runs.
        self._cancelled = CancelledCalls()
        self._cancel_subscription = self.create_subscription(
            String, cancel_topic(self.resolve_service_name(SERVICE)), self._on_cancel, CANCEL_QOS,
            callback_group=MutuallyExclusiveCallbackGroup())
        self._latest_cloud = None
        self._cloud_subscription = self.create_subscription(
            PointCloud2, self.get_parameter('cloud_topic').value, self._on_cloud, qos_profile_sensor_data,
            callback_group=MutuallyExclusiveCallbackGroup())
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        candidates = self.create_subscription(GraspArray, CANDIDATES_TOPIC, self._on_candidates, reliable,
                                              callback_group=work)
        self._publisher = self.create_publisher(GraspArray, VALIDATED_TOPIC, RESULT_QOS)
        self._status = self.create_publisher(String, STATUS_TOPIC, RESULT_QOS)
        self.get_logger().info(f'serving {self.resolve_service_name(self._service.srv_name)} (cancel on '
                               f'{self._cancel_subscription.topic_name}); topics '
                               f'{self._cloud_subscription.topic_name} + {candidates.topic_name} -> '
                               f'{self._publisher.topic_name} (outcomes on {self._status.topic_name}); '
                               f'{self._validator.params.protocol_tag}, '
                               f'{self._validator.pool.workers} workers')

    # ------------------------------------------------------------------ parameters
    def _declare(self, name, default, description):
        types = {str: ParameterType.PARAMETER_STRING, float: ParameterType.PARAMETER_DOUBLE,
                 bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER}
        descriptor = ParameterDescriptor(description=description, type=types[type(default)])
        self._defaults[name] = default
        self.declare_parameter(name, default, descriptor)

    def _current(self, overrides=None) -> dict:
        values = {name: self.get_parameter(name).value
                  for name in ('protocol', 'threshold_m', 'refinement', 'substeps', 'workers', 'cache_dir',
                               'collision_model', 'single_view', 'object_cache_size')}
        values.update(overrides or {})
        return values

    @staticmethod
    def _params(values: dict) -> PhysicsParams:
        if values['collision_model'] not in COLLISION_MODELS:
            raise ParameterError(f'collision_model {values["collision_model"]!r}; expected one of '
                                 f'{list(COLLISION_MODELS)}')
        params = PhysicsParams(protocol=values['protocol'], threshold_m=float(values['threshold_m']))
        return params.with_changes(refinement__enabled=bool(values['refinement']),
                                   solver__substeps=int(values['substeps']))

    def _make_validator(self, values: dict) -> PhysicsValidator:
        workers = int(values['workers']) or None
        validator = PhysicsValidator(self._params(values), workers=workers,
                                     cache_dir=values['cache_dir'] or None,
                                     collision_model=values['collision_model'],
                                     object_cache_size=values['object_cache_size'])
        validator.pool.start()      # the workers import MuJoCo now, not during the first request
        return validator

    def _refusal(self, values: dict) -> str | None:
        """Why these parameter values are refused (saying what is accepted), or None."""
        if values['protocol'] not in PROTOCOL_ACCELERATION:
            return f'protocol {values["protocol"]!r}; expected one of {sorted(PROTOCOL_ACCELERATION)}'
        if int(values['workers']) < 0:
            return f'workers {values["workers"]}; expected >= 0'
        if int(values['object_cache_size']) < 0:
            return f'object_cache_size {values["object_cache_size"]}; expected >= 0 (0: keep none)'
        try:
            self._params(values)
        except ParameterError as error:
            return str(error)
        return None

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = self._current({p.name: p.value for p in parameters})
        refusal = self._refusal(values)
        if refusal:
            return SetParametersResult(successful=False, reason=refusal)
        params = self._params(values)
        if any(p.name in ('workers', 'cache_dir') for p in parameters):
            self._validator.close()
            self._validator = self._make_validator(values)
        self._validator.params = params
        self._validator.collision_model = values['collision_model']
        self._validator.objects.resize(values['object_cache_size'])
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ requests
    def _target(self, cloud_msg, mesh_msg, frame_id: str):
        mesh = _mesh_from_msg(mesh_msg) if mesh_msg is not None else None
        has_cloud = cloud_msg is not None and cloud_msg.width * cloud_msg.height > 0
        if mesh is None or has_cloud:
            if cloud_msg is None:
                raise BadRequest(f'no object cloud received on {self._cloud_subscription.topic_name} yet')
            if cloud_msg.header.frame_id and frame_id and cloud_msg.header.frame_id != frame_id:
                raise BadRequest(f'cloud is in frame {cloud_msg.header.frame_id!r}, grasps in {frame_id!r}; '
                                 'send both in the same frame')
            points = cloud_to_xyz(cloud_msg, CloudCheck())
            if mesh is not None:
                check_mesh_near_cloud(mesh, points)
        viewpoint = viewpoint_of(self.get_parameter('single_view').value)
        return self._validator.prepare_object(mesh=mesh, cloud=None if mesh is not None else points,
                                              viewpoint=viewpoint)

    def _validate(self, grasps_msg: GraspArray, cloud_msg, mesh_msg, stop=None):
        if not grasps_msg.grasps:
            raise BadRequest('grasp array is empty; send at least one grasp')
        hand = hand_spec(grasps_msg.grasps[0].hand_name).name
        joint_names = self._validator.hand_model(hand).joint_names
        grasps = msg_to_grasp_set(grasps_msg, joint_names)
        target = self._target(cloud_msg, mesh_msg, grasps_msg.header.frame_id)
        result, _ = self._validator.validate(grasps, target, stop=stop)
        pregrasp = self._validator.hand_model(hand).pregrasp_theta(torch.as_tensor(result.theta)).numpy()
        message = grasp_set_to_msg(result, joint_names, grasps_msg.header, grasps_msg.request_id, pregrasp,
                                   hand_model=self._validator.hand_model(hand))
        return message, result

    def _on_validate(self, request, response):
        started = time.perf_counter()
        try:
            stop = self._stop_check(request, time.monotonic())
            response.grasps, result = self._validate(request.grasps, request.cloud, request.mesh, stop)
            response.num_valid = int(result.extras['valid'].sum())
            response.success = True
            response.message = self._outcome(result)
        except ValidationStopped as error:
            response.success = False
            response.message = f'stopped: {error}'
            self.get_logger().info(f'stopped a validation of {len(request.grasps.grasps)} grasps: {error}')
        except INPUT_ERRORS + (BadRequest,) as error:
            response.success = False
            response.message = str(error)
            self.get_logger().warn(f'refused a request: {error}')
        except Exception as error:  # the node keeps serving whatever a request does to the library
            response.success = False
            if self._closing.is_set():    # the workers closed under the validation: not a fault of it
                response.message = f'stopped: {SHUTTING_DOWN}'
                self.get_logger().info(f'stopped a validation of {len(request.grasps.grasps)} grasps: '
                                       f'{SHUTTING_DOWN}')
            else:
                response.message = f'internal error: {type(error).__name__}: {error}'
                self.get_logger().error(response.message)
        response.elapsed_s = time.perf_counter() - started
        return response

    def _on_cancel(self, msg: String) -> None:
        self._cancelled.add(msg.data)

    def _stop_check(self, request, received: float):
        """Return the validation's stop check: the caller's timeout passed, or it cancelled the call."""
        timeout_s, call_id = float(request.timeout_s), request.call_id
        if not (timeout_s >= 0.0 and math.isfinite(timeout_s)):
            raise BadRequest(f'timeout_s is {timeout_s}; expected seconds >= 0 (0: no limit)')

        def stop():
            if self._closing.is_set():
                return SHUTTING_DOWN
            if call_id and call_id in self._cancelled:
                return f'call {call_id!r} was cancelled by its caller'
            waited = time.monotonic() - received
            if timeout_s and waited > timeout_s:
                return f"the caller's timeout_s {timeout_s:g} s passed ({waited:.1f} s)"
            return None
        return stop

    def close(self) -> None:
        """Stop the worker processes; a validation still running answers that the node is shutting down."""
        self._closing.set()
        self._validator.close()

    def _on_cloud(self, msg: PointCloud2) -> None:
        self._latest_cloud = msg

    def _on_candidates(self, msg: GraspArray) -> None:
        # A topic has no caller to answer: every batch's outcome goes to ~/status, named by its request id.
        try:
            validated, result = self._validate(msg, self._latest_cloud, None)
        except Exception as error:  # the batch is dropped; the node keeps serving
            text = f'request {msg.request_id!r} refused: {len(msg.grasps)} candidates dropped: {error}'
            self.get_logger().warn(text)
            self._status.publish(String(data=text))
            return
        self._publisher.publish(validated)
        self._status.publish(String(data=f'request {msg.request_id!r}: {self._outcome(result)}'))

    def _outcome(self, result) -> str:
        """Return '<valid> of <n> grasps valid (<protocol>)', answering a service call or a topic batch."""
        return (f'{int(result.extras["valid"].sum())} of {len(result)} grasps valid '
                f'({self._validator.params.protocol_tag})')


def main(args=None):
    """Run the node until SIGINT/SIGTERM; the worker pool is closed before the node is destroyed."""
    sys.exit(run_node(PhysicsNode, close=PhysicsNode.close, args=args))


if __name__ == '__main__':
    main()
