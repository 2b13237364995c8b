"""selector_node: "grasp this object for 'pour'" as a service, an action and a topic pipeline.

Names are relative to the node's namespace (the launch file puts it in ``/dexgrasp``). Serves
``plan_functional_grasp`` (srv and action ``dexgrasp_msgs/PlanFunctionalGrasp``), keeps the latest cloud of
``cloud_topic`` (default ``object_cloud``, SensorDataQoS) for requests that send an empty cloud, plans for
every ``~/affordance`` text (std_msgs/String) against that latest cloud, and publishes the result on
``~/best_grasp`` (Grasp), ``~/candidates`` (GraspArray), ``~/affordance_map`` and ``~/markers`` (RViz), all
depth 1 and transient local, so a late RViz gets the last plan; every plan's outcome (service, action or
topic) goes to ``~/status``. The peers are reached at ``sample_grasps``, ``validate_grasps`` and
``segment_affordance`` in the same namespace (parameters ``*_service``).
"""
from concurrent.futures import ThreadPoolExecutor
import contextlib
import itertools
import sys
import threading
import time

from dexgrasp_msgs.action import PlanFunctionalGrasp as PlanAction
from dexgrasp_msgs.msg import AffordanceMap, Grasp, GraspArray, StageTiming
from dexgrasp_msgs.srv import PlanFunctionalGrasp, SampleGrasps, SegmentAffordance, ValidateGrasps
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from dexgrasp_hands.cloud_msgs import viewpoint_of
from dexgrasp_hands.hand_specs import hand_spec, UnknownHand
from dexgrasp_hands.ros_node import (
    cancel_topic, CANCEL_QOS, check_startup_parameters, CLOUD_TOPIC, RESULT_QOS, run_node, STATUS_TOPIC)
from .markers import plan_markers
from .planner import PlanError, Planner, PlanSettings, VALIDATION_MODES
from .selection import FREE_CHECKS, HOLD_PART_MAX_SHARE, SelectionConfig, SELECTION_MODES

EXECUTOR_THREADS = 8    # plans hold one while they wait: max_plans_in_flight stays below it
# A burst of requests waits in the service's DDS queue until a thread takes it; at the default depth of 10 the
# rest are dropped without a word (32 at once: 12 never answered). The queue holds any burst we then refuse.
REQUEST_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
NODE_NAME = 'selector_node'
# A stopping node that answered requests gives DDS this long to hand the answers over before it goes.
ANSWER_DELIVERY_S = 0.2
SERVICE = 'plan_functional_grasp'     # the service and the action


def _float(description: str, low: float, high: float) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, floating_point_range=[
        FloatingPointRange(from_value=low, to_value=high, step=0.0)])


def _integer(description: str, low: int, high: int) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, integer_range=[
        IntegerRange(from_value=low, to_value=high, step=1)])


PARAMETERS = {
    'hand': ('allegro', ParameterDescriptor(description='hand when a request names none')),
    # 256: best-first validates a few of them, so more candidates cost sampling time only (what
    # evaluate_functional measures); with validation 'all' every one goes through physics.
    'num_candidates': (256, _integer('grasps to sample when a request asks for 0', 1, 100000)),
    'max_candidates': (1024, _integer('largest num_candidates a request may ask for', 1, 100000)),
    'topic_seed': (-1, _integer('sampling seed of topic-pipeline plans; -1: random', -1, 2 ** 31 - 1)),
    'sample_timeout_s': (30.0, _float('seconds to wait for the sampler', 0.1, 3600.0)),
    'validate_timeout_s': (120.0, _float('seconds to wait for the physics node', 0.1, 3600.0)),
    'segment_timeout_s': (30.0, _float('seconds to wait for the affordance node', 0.1, 3600.0)),
    'service_wait_s': (10.0, _float('seconds to wait for a peer service to appear before giving up',
                                    0.0, 600.0)),
    'max_plans_in_flight': (4, _integer('plans run at once; one more is refused at once ("busy"); below the '
                                        f'executor\'s {EXECUTOR_THREADS} threads', 1, EXECUTOR_THREADS - 2)),
    'peer_lost_s': (0.25, _float('a stage fails once its peer service has had no server this long',
                                 0.0, 60.0)),
    'selection_mode': ('task', ParameterDescriptor(description=(
        "'task': hold the task's hold parts and keep its free parts free (pour: handle or body, spout and "
        "rim free); 'paper': the paper's rule, contact nearest the text's own region (pour: on the spout)"),
        additional_constraints=f'one of {SELECTION_MODES}')),
    'free_margin_m': (SelectionConfig.free_margin_m,
                      _float('task mode: a hand point this close to a free part blocks it', 0.0, 0.1)),
    'free_threshold': (SelectionConfig.free_threshold, _float(
        "task mode: a point is maybe free when its free score (its best free label's probability over its "
        "most likely label's) is at least this, surely free when a free label is its most likely; grasps "
        'that keep the maybe-free points free too come first; 1: surely free points only', 0.01, 1.0)),
    'free_check': ('aligned', ParameterDescriptor(description=(
        "task mode: 'aligned': the margin is in aligned distance, so only a hand point in front of a free "
        "part blocks it (a finger on a mug's outer wall leaves the inside free); 'distance': plain distance; "
        "'facing': aligned, and only where the hand faces the part (facing_cos)"),
        additional_constraints=f'one of {FREE_CHECKS}')),
    'single_view': (False, ParameterDescriptor(description=(
        'the cloud is one depth view in its camera frame: the frame origin is the viewpoint, and the '
        "cloud's normals are turned towards it (else towards the free side of each surface), and task mode "
        "also keeps free the free parts of the unseen side, guessed by mirroring the seen side"))),
    'validation': ('best_first', ParameterDescriptor(description=(
        "'best_first': rank the sampled grasps by the selection rule, validate them in that order "
        "validate_batch at a time and stop at the first best_first_k valid ones; 'all': validate every "
        'sampled grasp, then select'), additional_constraints=f'one of {VALIDATION_MODES}')),
    'validate_batch': (8, _integer('best-first: grasps per physics call', 1, 1024)),
    'best_first_k': (1, _integer('best-first: valid grasps to find before stopping', 1, 1024)),
    'max_validated': (256, _integer('best-first: grasps validated at most before giving up', 1, 100000)),
    'hold_sampling': (PlanSettings.hold_sampling, _float(
        'best-first, task mode: this share of the candidates is sampled on the hold part alone when it is a '
        f'small part (a handle, a stem: at most {HOLD_PART_MAX_SHARE:.0%} of the cloud), in place of as many '
        'whole-cloud ones; 0: none', 0.0, 0.9)),
    'recheck_refined': (PlanSettings.recheck_refined, ParameterDescriptor(description=(
        'task mode: after physics, the valid grasps whose refined hand still holds mostly the hold parts '
        '(contact where the skin faces the surface) and keeps the free parts free go first '
        '(recheck_look_past: how far best-first may look for one); false: the valid ones ranked as before'))),
    'recheck_look_past': (PlanSettings.recheck_look_past, _integer(
        'best-first, with recheck_refined: validate at most this many candidates past the batch of the first '
        'valid one, looking for one that keeps the task (0: that batch only, no extra physics)', 0, 100000)),
    'contact_threshold_m': (0.01, _float('aligned distance under which an object point is in contact',
                                         1e-4, 0.1)),
    'facing_cos': (SelectionConfig.facing_cos, _float(
        "a hand point is in contact with an object point only where the hand's outward normal and the "
        "object's have a dot product at most this (opposed: the skin faces the surface, so a finger pressed "
        'into a thin wall does not touch the inside behind it; the functional judge uses -0.5); 1: off, '
        'the default (on the unrefined candidates it changed nothing on the functional benchmark)',
        -1.0, 1.0)),
    'affordance_threshold': (-1.0, _float('score for the affordance region; < 0: the affordance node\'s',
                                          -1.0, 1.0)),
    'cloud_topic': (CLOUD_TOPIC, ParameterDescriptor(
        description='object cloud input (SensorDataQoS), kept for empty requests; relative names resolve in '
                    'the node namespace', read_only=True)),
    'sampler_service': ('sample_grasps', ParameterDescriptor(description="sampler_node's SampleGrasps",
                                                             read_only=True)),
    'physics_service': ('validate_grasps', ParameterDescriptor(description="physics_node's ValidateGrasps",
                                                               read_only=True)),
    'affordance_service': ('segment_affordance', ParameterDescriptor(
        description="affordance_node's SegmentAffordance", read_only=True)),
}


PEER_SERVICES = {'sample': (SampleGrasps, 'sampler_service'), 'validate': (ValidateGrasps, 'physics_service'),
                 'segment': (SegmentAffordance, 'affordance_service')}


class SelectorNode(Node):
    """Thin ROS adapter around Planner: requests in, plans out, results published."""

    def __init__(self):
        """Declare parameters, create clients, servers, subscriptions and publishers."""
        super().__init__(NODE_NAME)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        check_startup_parameters(self, self._check_parameters, PARAMETERS)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(lambda parameters: setattr(self.planner, 'settings',
                                                                         self._settings()))
        serve = ReentrantCallbackGroup()      # plans run concurrently, each in its own executor thread
        self._peers = ReentrantCallbackGroup()  # peer responses arrive while a plan waits
        clients = {stage: self._make_client(stage) for stage in PEER_SERVICES}
        # Made now, not when a plan gives up: a publisher matches its subscriber only after discovery.
        validate = clients['validate'].srv_name
        self._cancel_publishers = {validate: self.create_publisher(String, cancel_topic(validate),
                                                                   CANCEL_QOS)}
        self.planner = Planner(clients, self._settings(), self.get_logger(), self._make_client,
                               self.count_services, self._cancel_call)
        self._latest_cloud = None
        self._cloud_lock = threading.Lock()
        self._open_requests = 0         # service calls and action goals whose callback has not returned
        self._open_lock = threading.Lock()
        self._request_ids = itertools.count(1)
        self._cloud_subscription = self.create_subscription(
            PointCloud2, self.get_parameter('cloud_topic').value, self._on_cloud, qos_profile_sensor_data,
            callback_group=MutuallyExclusiveCallbackGroup())
        text = self.create_subscription(String, '~/affordance', self._on_affordance_text, 10,
                                        callback_group=serve)
        self._service = self.create_service(PlanFunctionalGrasp, SERVICE, self._on_plan_request,
                                            qos_profile=REQUEST_QOS, callback_group=serve)
        self._action_server = ActionServer(self, PlanAction, SERVICE, self._on_goal,
                                           goal_callback=lambda goal: GoalResponse.ACCEPT,
                                           cancel_callback=lambda goal: CancelResponse.ACCEPT,
                                           goal_service_qos_profile=REQUEST_QOS,
                                           result_service_qos_profile=REQUEST_QOS,
                                           cancel_service_qos_profile=REQUEST_QOS, callback_group=serve)
        self.best_publisher = self.create_publisher(Grasp, '~/best_grasp', RESULT_QOS)
        self.candidates_publisher = self.create_publisher(GraspArray, '~/candidates', RESULT_QOS)
        self.affordance_publisher = self.create_publisher(AffordanceMap, '~/affordance_map', RESULT_QOS)
        self.markers_publisher = self.create_publisher(MarkerArray, '~/markers', RESULT_QOS)
        # The posed hand as RViz triangles costs up to 0.26 s (EZGripper's meshes: 100k vertices as Points):
        # built on this thread once the plan has been answered, not on the robot's time.
        self._marker_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix='markers')
        self.status_publisher = self.create_publisher(String, STATUS_TOPIC, RESULT_QOS)
        peers = ', '.join(client.srv_name for client in clients.values())
        self.get_logger().info(f'ready: {self.resolve_service_name(self._service.srv_name)} (service and '
                               f'action); clouds from '
                               f'{self._cloud_subscription.topic_name}, texts on {text.topic_name}; peers '
                               f'{peers}; results on {self.best_publisher.topic_name} ... '
                               f'(outcomes on {self.status_publisher.topic_name})')

    def _make_client(self, stage: str):
        service_type, parameter = PEER_SERVICES[stage]
        # The resolved name (namespace and remaps applied), so that messages name the service one can call.
        name = self.resolve_service_name(self.get_parameter(parameter).value)
        return self.create_client(service_type, name, callback_group=self._peers)

    def _cancel_call(self, service_name: str, call_id: str) -> None:
        publisher = self._cancel_publishers.get(service_name)
        if publisher is not None:
            publisher.publish(String(data=call_id))

    # ------------------------------------------------------------------ parameters
    def _settings(self) -> PlanSettings:
        value = lambda name: self.get_parameter(name).value  # noqa: E731
        return PlanSettings(
            default_hand=value('hand'), default_candidates=value('num_candidates'),
            max_candidates=value('max_candidates'), sample_timeout_s=value('sample_timeout_s'),
            validate_timeout_s=value('validate_timeout_s'), segment_timeout_s=value('segment_timeout_s'),
            service_wait_s=value('service_wait_s'), max_plans_in_flight=value('max_plans_in_flight'),
            peer_lost_s=value('peer_lost_s'),
            affordance_threshold=value('affordance_threshold'),
            selection=SelectionConfig(contact_threshold_m=value('contact_threshold_m'),
                                      mode=value('selection_mode'), free_margin_m=value('free_margin_m'),
                                      free_check=value('free_check'), free_threshold=value('free_threshold'),
                                      facing_cos=value('facing_cos')),
            viewpoint=viewpoint_of(value('single_view')),
            validation=value('validation'), validate_batch=value('validate_batch'),
            best_first_k=value('best_first_k'), max_validated=value('max_validated'),
            hold_sampling=value('hold_sampling'), recheck_refined=value('recheck_refined'),
            recheck_look_past=value('recheck_look_past'))

    def _check_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'validation' and parameter.value not in VALIDATION_MODES:
                return SetParametersResult(successful=False, reason=f'validation {parameter.value!r}: '
                                                                    f'expected one of {VALIDATION_MODES}')
            if parameter.name == 'selection_mode' and parameter.value not in SELECTION_MODES:
                return SetParametersResult(successful=False, reason=f'selection_mode {parameter.value!r}: '
                                                                    f'expected one of {SELECTION_MODES}')
            if parameter.name == 'free_check' and parameter.value not in FREE_CHECKS:
                return SetParametersResult(successful=False, reason=f'free_check {parameter.value!r}: '
                                                                    f'expected one of {FREE_CHECKS}')
            if parameter.name == 'hand':
                try:
                    hand_spec(parameter.value)
                except UnknownHand as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def _on_cloud(self, cloud: PointCloud2) -> None:
        with self._cloud_lock:
            self._latest_cloud = cloud

    def _cloud_for(self, cloud: PointCloud2) -> PointCloud2:
        if cloud.width * cloud.height > 0:
            return cloud
        with self._cloud_lock:
            latest = self._latest_cloud
        if latest is None:
            topic = self._cloud_subscription.topic_name
            raise PlanError('request', f'the request has an empty cloud and nothing has arrived on {topic} '
                                       'yet')
        return latest

    # ------------------------------------------------------------------ entry points
    @contextlib.contextmanager
    def _answering(self):
        """Count a request from its arrival until its callback returns (rclpy then sends the answer)."""
        with self._open_lock:
            self._open_requests += 1
        try:
            yield
        finally:
            with self._open_lock:
                self._open_requests -= 1

    def open_requests(self) -> int:
        """How many service calls and action goals are being answered now."""
        with self._open_lock:
            return self._open_requests

    def wait_for_answers(self, timeout_s: float, delivery_s: float = ANSWER_DELIVERY_S) -> bool:
        """Wait until every request's callback has returned, then ``delivery_s`` for the answers to go out.

        The executor must keep spinning meanwhile (run_node's before_stop does): rclpy sends an action's
        result from a task it queues on the executor when the goal's callback returns.
        """
        deadline = time.monotonic() + timeout_s
        while self.open_requests() and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(delivery_s)
        return self.open_requests() == 0

    def _on_plan_request(self, request, response):
        with self._answering():
            self._run(request, response, via='service')
            return response

    def _on_goal(self, goal_handle):
        with self._answering():
            return self._execute_goal(goal_handle)

    def _execute_goal(self, goal_handle):
        def report(stage, progress):
            goal_handle.publish_feedback(PlanAction.Feedback(stage=stage, progress=progress,
                                                             message=f'running {stage}'))
        result = PlanAction.Result()
        self._run(goal_handle.request, result, report, lambda: goal_handle.is_cancel_requested, via='action')
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _on_affordance_text(self, text: String) -> None:
        """Topic pipeline: plan for the text against the latest cloud; the outcome goes to ~/status."""
        seed = self.get_parameter('topic_seed').value
        request = PlanFunctionalGrasp.Request(affordance=text.data, seed=seed)
        response = PlanFunctionalGrasp.Response()
        self._run(request, response, via='topic')

    def _run(self, request, response, report=lambda stage, progress: None, cancelled=lambda: False,
             via: str = 'service') -> None:
        """Fill ``response`` (service response or action result); every request gets an answer.

        Every plan's outcome also goes to ``~/status``: "'<affordance>' succeeded|failed: <message>
        (<request id>, <service|action|topic>)".
        """
        request_id = f'plan-{next(self._request_ids)}'
        try:
            self._plan_into(request_id, request, response, report, cancelled)
        finally:
            outcome = 'succeeded' if response.success else 'failed'
            self.status_publisher.publish(String(
                data=f'{request.affordance!r} {outcome}: {response.message} ({request_id}, {via})'))

    def _plan_into(self, request_id: str, request, response, report, cancelled) -> None:
        try:
            cloud = self._cloud_for(request.cloud)
            result = self.planner.plan(request_id, cloud, request.mesh, request.affordance,
                                       request.hand, request.num_candidates, request.seed, report, cancelled)
        except PlanError as error:
            response.success = False
            response.message = str(error)
            self.get_logger().warning(f'{request_id}: {error}')
            return
        except Exception as error:  # a bug must not take the node down: answer and log it
            response.success = False
            response.message = f'internal error: {type(error).__name__}: {error}'
            self.get_logger().error(f'{request_id}: {response.message}')
            return
        response.success = True
        response.message = result.message
        response.best_grasp = result.best
        response.candidates = result.candidates
        response.affordance_map = result.affordance_map
        response.timings = [StageTiming(stage=stage, seconds=float(seconds))
                            for stage, seconds in result.timings.items()]
        self._publish(result)
        self.get_logger().info(f'{request_id}: {result.message}; total {result.timings["total"]:.2f} s')

    def _publish(self, result) -> None:
        self.best_publisher.publish(result.best)
        self.candidates_publisher.publish(result.candidates)
        self.affordance_publisher.publish(result.affordance_map)
        self._marker_thread.submit(self._publish_markers, result)

    def _publish_markers(self, result) -> None:
        try:
            model = self.planner._hand_model(result.best.hand_name)
            self.markers_publisher.publish(plan_markers(result, model))
        except Exception as error:  # markers are a view of the result: never more than a warning
            self.get_logger().warning(f'markers not published: {type(error).__name__}: {error}')

    def close(self) -> None:
        """Drop markers not yet built (the node is going)."""
        self._marker_thread.shutdown(wait=False, cancel_futures=True)


def _answer_open_plans(node: SelectorNode) -> None:
    """On SIGINT/SIGTERM: every running plan answers (service) or is aborted (action) before the node goes."""
    answering = node.open_requests() > 0 or node.planner.in_flight() > 0
    node.planner.stop(f'{NODE_NAME} is shutting down; send the request again once it is back', wait_s=1.0)
    node.wait_for_answers(1.0, ANSWER_DELIVERY_S if answering else 0.0)


def main(args=None):
    """Run the selector node with a multithreaded executor (plans wait on peers without blocking it)."""
    sys.exit(run_node(SelectorNode, num_threads=EXECUTOR_THREADS, args=args, before_stop=_answer_open_plans,
                      close=SelectorNode.close))


if __name__ == '__main__':
    main()
