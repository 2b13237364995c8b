"""benchmark_reliability: bad and extreme inputs, concurrency and a dead peer, against the four running nodes.

Starts the four installed nodes (as ``run_graph`` does), then over real DDS:

- the corpus: at least 40 bad or extreme requests for each service and for the action (malformed
  PointCloud2 layouts, NaN/inf, too few / identical / collinear / planar points, millimetre and
  sub-millimetre units, huge clouds, bad texts, hands, counts, grasps and meshes). Every case says what a
  right answer is: a refusal (``success: false`` with a message), an acceptance, or either. A case is
  *answered* when a response comes within ``--case-timeout``, a *hang* when none does, a *crash* when a node
  process exits, and a *wrong answer* when the response contradicts the expectation (a bad input accepted, a
  good one refused for its input, an empty message, or an "internal error");
- concurrency: ``--concurrent`` plans at once; every one must be answered (a plan, or "busy");
- a dead peer: the physics node is stopped (SIGINT, then in a second round SIGKILL) while a plan waits for
  it; the time from the signal to the selector's answer;
- memory: the peak resident memory (VmHWM) of every node with its worker processes.

It prints one table; ``tests/reliability`` asserts the same figures.
"""
import argparse
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

CLOUD_CASES_MIN = 30
# What each node logs once it serves (its services exist and its model is loaded).
READY_WORDS = {'sampler_node': 'ready:', 'physics_node': 'serving', 'affordance_node': 'serving',
               'selector_node': 'ready:'}


@dataclass
class Case:
    """One request and what a right answer to it is: 'refuse', 'accept' or 'either'."""

    service: str
    name: str
    request: object
    expect: str = 'refuse'


@dataclass
class Outcome:
    """What happened to one case."""

    case: Case
    answered: bool
    success: bool = False
    message: str = ''
    seconds: float = 0.0
    crashed: list = field(default_factory=list)
    response: object = None     # the answer itself (a response or an action result), when there was one

    @property
    def wrong(self) -> str:
        """Return the reason this answer is wrong; empty when it is right or there was none."""
        if not self.answered:
            return ''
        if not self.success and not self.message.strip():
            return 'refused without a message'
        if 'internal error' in self.message:
            return 'internal error'
        if self.case.expect == 'refuse' and self.success:
            return 'accepted a bad input'
        if self.case.expect == 'accept' and not self.success and _blames_input(self.message):
            return 'refused a good input'
        return ''


@dataclass
class _Refused:
    message: str
    success: bool = False


def _blames_input(message: str) -> bool:
    return message.startswith('request:') or 'cloud' in message.split(';')[0]


# ---------------------------------------------------------------------------------------------- the corpus
def _fields(*specs):
    from sensor_msgs.msg import PointField
    return [PointField(name=name, offset=offset, datatype=datatype, count=count)
            for name, offset, datatype, count in specs]


def bad_clouds(points: np.ndarray, frame: str = 'camera') -> list:
    """Return (name, PointCloud2, expect) of malformed, degenerate and extreme clouds made from a good one."""
    from sensor_msgs.msg import PointCloud2, PointField
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    F32, F64 = PointField.FLOAT32, PointField.FLOAT64
    xyz = (('x', 0, F32, 1), ('y', 4, F32, 1), ('z', 8, F32, 1))
    header = Header(frame_id=frame)
    points = np.asarray(points, dtype=np.float32)
    rng = np.random.default_rng(0)

    def cloud(values=points, **changes):
        msg = xyz_to_cloud(values, header)
        for key, value in changes.items():
            setattr(msg, key, value)
        return msg

    nan_one = points.copy()
    nan_one[3] = np.nan
    inf_one = points.copy()
    inf_one[5, 1] = np.inf
    organized = points[:len(points) // 8 * 8].copy()
    organized[::5] = np.nan
    big = np.concatenate([points + rng.normal(scale=0.001, size=points.shape).astype(np.float32)
                          for _ in range(12)])
    record = np.zeros(len(points), dtype=[('x', '>f8'), ('y', '>f8'), ('z', '>f8'), ('rgb', '>u4'),
                                          ('pad', 'V4')])
    record['x'], record['y'], record['z'] = points.T
    big_endian = PointCloud2(header=header, height=1, width=len(points), point_step=32,
                             row_step=32 * len(points), is_bigendian=True, is_dense=True,
                             fields=_fields(('x', 0, F64, 1), ('y', 8, F64, 1), ('z', 16, F64, 1),
                                            ('rgb', 24, PointField.UINT32, 1)),
                             data=record.tobytes())
    plane = np.c_[rng.uniform(-0.05, 0.05, (len(points), 2)), np.zeros(len(points))]
    line = np.outer(np.linspace(0, 0.1, len(points)), [1.0, 0.5, 0.2])
    cases = [
        ('point_step 4 for 12 bytes of fields', cloud(point_step=4), 'refuse'),
        ('height 2, row_step 24576, data for one row',
         cloud(height=2, width=len(points) // 2, row_step=24576), 'refuse'),
        ('x field with count 3', cloud(fields=_fields(('x', 0, F32, 3), *xyz[1:])), 'refuse'),
        ('x field of INT16', cloud(fields=_fields(('x', 0, PointField.INT16, 1), *xyz[1:])), 'refuse'),
        ('unknown datatype 42', cloud(fields=_fields(('x', 0, 42, 1), *xyz[1:])), 'refuse'),
        ('y overlapping x', cloud(fields=_fields(xyz[0], ('y', 2, F32, 1), xyz[2])), 'refuse'),
        ('duplicate x field', cloud(fields=_fields(*xyz, ('x', 0, F32, 1))), 'refuse'),
        ('z past point_step', cloud(fields=_fields(*xyz[:2], ('z', 10, F32, 1))), 'refuse'),
        ('field with count 0', cloud(fields=_fields(*xyz, ('i', 12, F32, 0))), 'refuse'),
        ('row_step shorter than a row', cloud(row_step=12), 'refuse'),
        ('row_step 0', cloud(row_step=0), 'refuse'),
        ('point_step 0', cloud(point_step=0), 'refuse'),
        ('data one byte short', cloud(data=bytes(cloud().data)[:-1]), 'refuse'),
        ('data 12 bytes too long', cloud(data=bytes(cloud().data) + bytes(12)), 'refuse'),
        ('no z field', cloud(fields=_fields(*xyz[:2])), 'refuse'),
        ('no fields', cloud(fields=[]), 'refuse'),
        ('height 0', cloud(height=0), 'refuse'),
        ('3 points', cloud(points[:3]), 'refuse'),
        ('all NaN, says dense', cloud(np.full_like(points, np.nan)), 'refuse'),
        ('one NaN point, says dense', cloud(nan_one), 'refuse'),
        ('one inf coordinate, says dense', cloud(inf_one), 'refuse'),
        ('identical points', cloud(np.tile(points[:1], (len(points), 1))), 'refuse'),
        ('collinear points', cloud(line), 'refuse'),
        ('planar points', cloud(plane), 'refuse'),
        ('millimetres', cloud(points * 1000), 'refuse'),
        ('sub-millimetre object', cloud(points * 0.005), 'refuse'),
        ('5 km from the origin', cloud(points + 5000), 'refuse'),
        ('1e30 coordinates', cloud(points * 1e30), 'refuse'),
        ('width 2^31 without data', cloud(width=2 ** 31 - 1, row_step=12 * (2 ** 31 - 1)), 'refuse'),
        ('5e6 points announced, 12 bytes sent', cloud(points[:1], width=5_000_000, row_step=60_000_000),
         'refuse'),
        ('organized with NaN pixels, not dense', cloud(organized, height=8, width=len(organized) // 8,
                                                       row_step=12 * (len(organized) // 8), is_dense=False),
         'accept'),
        ('big-endian float64 with padding', big_endian, 'accept'),
        (f'{len(big)} points (downsampled)', cloud(big), 'accept'),
    ]
    return cases


def _mesh(vertices, faces):
    from geometry_msgs.msg import Point
    from shape_msgs.msg import Mesh, MeshTriangle
    return Mesh(vertices=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in vertices],
                triangles=[MeshTriangle(vertex_indices=[int(i) for i in face]) for face in faces])


def corpus(points: np.ndarray, grasps, namespace: str = '/dexgrasp') -> list:
    """Return every Case for the four services and the action; ``grasps``: the sampler's for ``points``."""
    from dexgrasp_msgs.action import PlanFunctionalGrasp as PlanAction
    from dexgrasp_msgs.srv import PlanFunctionalGrasp, SampleGrasps, SegmentAffordance, ValidateGrasps
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    import trimesh
    header = Header(frame_id='camera')
    good = xyz_to_cloud(points, header)
    clouds = bad_clouds(points)
    cases = []
    for name, cloud, expect in clouds:
        cases.append(Case('sample', name, SampleGrasps.Request(cloud=cloud, hand='allegro', num_grasps=4,
                                                               seed=0), expect))
        cases.append(Case('segment', name, SegmentAffordance.Request(cloud=cloud, text='pour'), expect))
        cases.append(Case('validate', name, ValidateGrasps.Request(cloud=cloud, grasps=grasps), expect))
        plan_expect = 'either' if expect == 'accept' else expect    # a plan may fail later for other reasons
        cases.append(Case('plan', name, PlanFunctionalGrasp.Request(cloud=cloud, affordance='pour',
                                                                    hand='allegro', num_candidates=8,
                                                                    seed=0), plan_expect))
        cases.append(Case('action', name, PlanAction.Goal(cloud=cloud, affordance='pour', hand='allegro',
                                                          num_candidates=8, seed=0), plan_expect))
    for name, hand, count in (('unknown hand', 'robotiq_2f', 4), ('hand by class number', '7', 4),
                              ('10^5 grasps', 'allegro', 100000), ('hand with more words', 'allegro hand', 4),
                              ('2^32-1 grasps', 'allegro', 2 ** 32 - 1)):
        cases.append(Case('sample', name, SampleGrasps.Request(cloud=good, hand=hand, num_grasps=count)))
    cases.append(Case('sample', 'seed 2^63-1', SampleGrasps.Request(cloud=good, hand='allegro', num_grasps=2,
                                                                    seed=2 ** 63 - 1), 'accept'))
    cases.append(Case('sample', 'seed -2^63', SampleGrasps.Request(cloud=good, hand='allegro', num_grasps=2,
                                                                   seed=-2 ** 63), 'accept'))
    texts = (('empty text', '', 'refuse'), ('blank text', ' \t\n', 'refuse'),
             ('100 kB text', 'pour ' * 20000, 'either'), ('control characters', '\x01\x02\x7f', 'refuse'),
             ('emoji', '\U0001F37A\U0001F37A', 'either'), ('nonsense word', 'xqzzvk', 'either'),
             ('SQL', "'; DROP TABLE grasps; --", 'either'))
    for name, text, expect in texts:
        cases.append(Case('segment', name, SegmentAffordance.Request(cloud=good, text=text), expect))
    cases += _grasp_cases(good, grasps, trimesh)
    for name, fields, expect in (
            ('empty affordance', {'affordance': ''}, 'refuse'),
            ('blank affordance', {'affordance': '  '}, 'refuse'),
            ('unknown hand', {'hand': 'robotiq_2f'}, 'refuse'),
            ('10^5 candidates', {'num_candidates': 100000}, 'refuse'),
            ('2^32-1 candidates', {'num_candidates': 2 ** 32 - 1}, 'refuse'),
            ('mesh with a triangle past its vertices', {'mesh': _mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                                                      [[0, 1, 7]])}, 'refuse'),
            ('empty cloud, nothing on the topic', {'cloud': xyz_to_cloud(np.zeros((0, 3)), header)},
             'refuse')):
        request = dict({'cloud': good, 'affordance': 'pour', 'hand': 'allegro', 'num_candidates': 8,
                        'seed': 0}, **fields)
        cases.append(Case('plan', name, PlanFunctionalGrasp.Request(**request), expect))
        cases.append(Case('action', name, PlanAction.Goal(**request), expect))
    return cases


def _grasp_cases(good_cloud, grasps, trimesh) -> list:
    import copy
    from dexgrasp_msgs.srv import ValidateGrasps
    cases = []

    def changed(name, change, expect='refuse', cloud=good_cloud, mesh=None, **fields):
        array = copy.deepcopy(grasps)
        change(array)
        request = ValidateGrasps.Request(cloud=cloud, grasps=array, **fields)
        if mesh is not None:
            request.mesh = mesh
        cases.append(Case('validate', name, request, expect))

    def each(function):
        return lambda array: [function(grasp) for grasp in array.grasps]

    changed('no grasps', lambda a: a.grasps.clear())
    changed('NaN position', each(lambda g: setattr(g.pose.pose.position, 'x', float('nan'))))
    changed('position 1e6 m', each(lambda g: setattr(g.pose.pose.position, 'x', 1e6)))
    changed('zero quaternion', each(lambda g: setattr(g.pose.pose.orientation, 'w', 0.0) or
                                    setattr(g.pose.pose.orientation, 'x', 0.0) or
                                    setattr(g.pose.pose.orientation, 'y', 0.0) or
                                    setattr(g.pose.pose.orientation, 'z', 0.0)))
    changed('1e300-rad joints', each(lambda g: setattr(g.posture, 'position', [1e300] * len(g.posture.name))))
    changed('inf joints', each(lambda g: setattr(g.posture, 'position',
                                                 [float('inf')] * len(g.posture.name))))
    changed('one joint missing', each(lambda g: (setattr(g.posture, 'name', list(g.posture.name)[:-1]),
                                                 setattr(g.posture, 'position',
                                                         list(g.posture.position)[:-1]))))
    changed('unknown joint names', each(lambda g: setattr(g.posture, 'name', [f'j{i}' for i in
                                                                              range(len(g.posture.name))])))
    changed('unknown hand', each(lambda g: setattr(g, 'hand_name', 'robotiq_2f')))
    changed('mixed hands', lambda a: setattr(a.grasps[0], 'hand_name', 'barrett'))
    changed("another hand's class", each(lambda g: setattr(g, 'hand_class', 4)))
    changed('hand class 200', each(lambda g: setattr(g, 'hand_class', 200)))
    changed('hand class 0 (left unset)', each(lambda g: setattr(g, 'hand_class', 0)), 'accept')
    changed('2000 grasps', lambda a: a.grasps.extend(copy.deepcopy(a.grasps[0]) for _ in range(2000)))
    changed('cloud in another frame', lambda a: setattr(a.header, 'frame_id', 'elsewhere'))
    changed('mesh triangle past its vertices', lambda a: None,
            mesh=_mesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 9]]))
    changed('degenerate mesh (all triangles flat)', lambda a: None,
            mesh=_mesh([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], [[0, 1, 2]] * 10))
    changed('open mesh (one triangle)', lambda a: None,
            mesh=_mesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]]))
    box = trimesh.creation.box([0.08, 0.08, 0.1])
    changed('mesh in millimetres', lambda a: None, mesh=_mesh(box.vertices * 1000, box.faces))
    changed('mesh 10 m from the cloud', lambda a: None,
            mesh=_mesh(box.vertices + [10.0, 0.0, 0.0], box.faces))
    changed('no cloud, no mesh', lambda a: None, cloud=type(good_cloud)())
    changed('negative timeout_s', lambda a: None, timeout_s=-1.0)
    changed('NaN timeout_s', lambda a: None, timeout_s=float('nan'))
    changed('timeout_s 1e300 and a call id', lambda a: None, 'accept', timeout_s=1e300, call_id='x' * 1000)
    return cases


# ---------------------------------------------------------------------------------------------- running it
class Runner:
    """One rclpy node that calls the graph's services and action and watches its processes."""

    def __init__(self, graph, namespace: str = '/dexgrasp'):
        """Create the clients (100-deep queues: a burst of answers must not be dropped on our side)."""
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.qos import QoSProfile
        from dexgrasp_msgs.action import PlanFunctionalGrasp as PlanAction
        from dexgrasp_msgs.srv import PlanFunctionalGrasp, SampleGrasps, SegmentAffordance, ValidateGrasps
        self.rclpy, self.graph = rclpy, graph
        rclpy.init()
        self.node = rclpy.create_node('dexgrasp_reliability')
        deep = QoSProfile(depth=100)
        ns = namespace.rstrip('/')
        self.clients = {
            'sample': self.node.create_client(SampleGrasps, f'{ns}/sample_grasps', qos_profile=deep),
            'validate': self.node.create_client(ValidateGrasps, f'{ns}/validate_grasps', qos_profile=deep),
            'segment': self.node.create_client(SegmentAffordance, f'{ns}/segment_affordance',
                                               qos_profile=deep),
            'plan': self.node.create_client(PlanFunctionalGrasp, f'{ns}/plan_functional_grasp',
                                            qos_profile=deep)}
        self.action = ActionClient(self.node, PlanAction, f'{ns}/plan_functional_grasp',
                                   goal_service_qos_profile=deep, result_service_qos_profile=deep)

    def close(self) -> None:
        """Destroy the node and shut rclpy down."""
        self.node.destroy_node()
        self.rclpy.try_shutdown()

    def spin_until(self, done, timeout_s: float) -> bool:
        """Spin until ``done()`` or the timeout; return ``done()``."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.rclpy.spin_once(self.node, timeout_sec=0.02)
        return done()

    def send(self, case: Case):
        """Start a case; return a callable giving (answered, response) once it is done."""
        if case.service == 'action':
            goal = self.action.send_goal_async(case.request)
            state = {}

            def result():
                if 'result' in state:
                    return state['result'].done()
                if goal.done():
                    handle = goal.result()
                    if not handle.accepted:
                        return True
                    state['result'] = handle.get_result_async()
                return False

            def response():
                if 'result' in state:
                    return state['result'].result().result
                return _Refused(f'goal rejected: {goal.result()}')
            return result, response
        future = self.clients[case.service].call_async(case.request)
        return future.done, future.result

    def run(self, case: Case, timeout_s: float) -> Outcome:
        """Run one case to its answer, a hang or a crash."""
        started = time.monotonic()
        done, result = self.send(case)
        answered = self.spin_until(lambda: done() or bool(self.graph.dead()), timeout_s) and done()
        seconds = time.monotonic() - started
        response = result() if answered else None
        if response is None:
            return Outcome(case, False, seconds=seconds, crashed=self.graph.dead())
        return Outcome(case, True, bool(response.success), response.message, seconds, self.graph.dead(),
                       response)

    def set_selector_parameter(self, name: str, value, namespace: str = '/dexgrasp') -> bool:
        """Set a string, float or integer parameter of the selector node; return whether it took."""
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter as Value
        service = f'{namespace.rstrip("/")}/selector_node/set_parameters'
        client = self.node.create_client(SetParameters, service)
        try:
            if not client.wait_for_service(timeout_sec=10.0):
                return False
            value = Value(name, value=value).get_parameter_value()
            future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=value)]))
            return self.spin_until(future.done, 10.0) and future.result().results[0].successful
        finally:
            self.node.destroy_client(client)

    def wait_for_servers(self, timeout_s: float) -> None:
        """Block until every client and the action have a server."""
        ready = lambda: (all(c.service_is_ready() for c in self.clients.values())  # noqa: E731
                         and self.action.server_is_ready())
        if not self.spin_until(ready, timeout_s):
            raise TimeoutError(f'servers not up after {timeout_s:.0f} s (dead: {self.graph.dead()})')


def sample_good_grasps(runner: Runner, points: np.ndarray, hand: str = 'allegro', count: int = 4):
    """Return a GraspArray the running sampler makes for ``points`` (the validate cases start from it)."""
    from dexgrasp_msgs.srv import SampleGrasps
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    outcome = runner.run(Case('sample', 'good', SampleGrasps.Request(
        cloud=xyz_to_cloud(points, Header(frame_id='camera')), hand=hand, num_grasps=count, seed=0),
        'accept'), 120.0)
    if not (outcome.answered and outcome.success):
        raise RuntimeError(f'the sampler does not answer a good request: {outcome.message}')
    done, result = runner.send(Case('sample', 'good', SampleGrasps.Request(
        cloud=xyz_to_cloud(points, Header(frame_id='camera')), hand=hand, num_grasps=count, seed=0)))
    runner.spin_until(done, 120.0)
    return result().grasps


def run_corpus(runner: Runner, cases: list, timeout_s: float) -> list:
    """Run the cases one after the other; stop a service's cases once one of its nodes died."""
    outcomes = []
    for case in cases:
        if runner.graph.dead():
            outcomes.append(Outcome(case, False, crashed=runner.graph.dead()))
            continue
        outcomes.append(runner.run(case, timeout_s))
    return outcomes


def concurrent_plans(runner: Runner, points: np.ndarray, count: int, timeout_s: float) -> dict:
    """Send ``count`` plans at once; return how many were answered, planned, refused busy, and the slowest."""
    from dexgrasp_msgs.srv import PlanFunctionalGrasp
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    started = time.monotonic()
    futures = [runner.clients['plan'].call_async(PlanFunctionalGrasp.Request(
        cloud=xyz_to_cloud(points, Header(frame_id=f'frame_{i}')), affordance='pour', hand='allegro',
        num_candidates=8, seed=i)) for i in range(count)]
    done_at = {}

    def all_done():
        for i, future in enumerate(futures):
            if future.done() and i not in done_at:
                done_at[i] = time.monotonic() - started
        return len(done_at) == count
    runner.spin_until(all_done, timeout_s)
    responses = [f.result() for f in futures if f.done()]
    busy = sum(r.message.startswith('busy:') for r in responses)
    mixed = sum(r.success and r.best_grasp.pose.header.frame_id != f'frame_{i}'
                for i, r in enumerate(f.result() for f in futures) if r is not None)
    return {'sent': count, 'answered': len(responses), 'busy': busy, 'planned': len(responses) - busy,
            'succeeded': sum(r.success for r in responses), 'mixed': mixed,
            'slowest_s': max(done_at.values(), default=float('nan')),
            'busy_slowest_s': max((done_at[i] for i, f in enumerate(futures)
                                   if f.done() and f.result().message.startswith('busy:')), default=0.0),
            'messages': sorted({r.message.split(';')[0][:80] for r in responses})}


def steady_load(runner: Runner, points: np.ndarray, period_s: float, duration_s: float,
                grace_s: float = 120.0, window_s: float = 60.0) -> dict:
    """One plan every ``period_s`` for ``duration_s``; latency percentiles per window, refusals, silences.

    A failure that blames a lost peer while every node runs ('went away') is a false alarm of the fast
    failure on a dead peer: counted apart.
    """
    sent, started = [], time.monotonic()
    while time.monotonic() - started < duration_s:
        if len(sent) * period_s <= time.monotonic() - started:
            request = _plan_request(points, seed=len(sent))
            sent.append((time.monotonic(), runner.clients['plan'].call_async(request), {}))
        runner.rclpy.spin_once(runner.node, timeout_sec=0.01)
        _note_latencies(sent)
    deadline = time.monotonic() + grace_s
    runner.spin_until(lambda: _note_latencies(sent) or time.monotonic() > deadline, grace_s + 1.0)
    messages = [future.result().message if future.done() else None for _, future, _ in sent]
    planned = [(at - started, done['latency_s']) for (at, _, done), message in zip(sent, messages)
               if message is not None and not message.startswith('busy:')]
    latencies = np.array([latency for _, latency in planned])
    windows = [np.array([latency for at, latency in planned if start <= at < start + window_s])
               for start in np.arange(0.0, duration_s, window_s)]
    halves = [np.array([latency for at, latency in planned if (at < duration_s / 2) == first])
              for first in (True, False)]
    return {'sent': len(sent), 'answered': sum(m is not None for m in messages),
            'busy': sum(m is not None and m.startswith('busy:') for m in messages),
            'succeeded': sum(f.done() and f.result().success for _, f, _ in sent),
            'peer_false_alarms': sum(m is not None and 'went away' in m for m in messages),
            'failures': sorted({m.split(';')[0][:100] for (_, f, _), m in zip(sent, messages)
                                if m is not None and not f.result().success and not m.startswith('busy:')}),
            'p50_s': float(np.median(latencies)) if len(latencies) else float('nan'),
            'p95_s': _p95(latencies),
            'p95_first_half_s': _p95(halves[0]), 'p95_second_half_s': _p95(halves[1]),
            'p95_per_window_s': [_p95(w) for w in windows], 'window_s': window_s, 'period_s': period_s}


def _note_latencies(sent: list) -> bool:
    """Record the latency of every plan answered since the last look; return whether all are answered."""
    for at, future, done in sent:
        if future.done() and not done:
            done['latency_s'] = time.monotonic() - at
    return all(future.done() for _, future, _ in sent)


def _p95(values) -> float:
    return float(np.percentile(values, 95)) if len(values) else float('nan')


def repeated_requests(runner: Runner, points: np.ndarray, grasps, count: int, reports: int = 4) -> dict:
    """Send ``count`` good requests one after the other, in turn to the four services; memory along the way.

    Returns the resident (VmRSS) and peak (VmHWM) memory of every node (with its workers) before, after each
    ``count / reports`` requests, the answers that failed, and the seconds taken.
    """
    from dexgrasp_msgs.srv import SampleGrasps, SegmentAffordance, ValidateGrasps
    cloud = _plan_request(points).cloud
    grasps = _in_frame(grasps, cloud.header.frame_id)
    requests = [('sample', SampleGrasps.Request(cloud=cloud, hand='allegro', num_grasps=4, seed=0)),
                ('segment', SegmentAffordance.Request(cloud=cloud, text='pour')),
                ('validate', ValidateGrasps.Request(cloud=cloud, grasps=grasps)),
                ('plan', _plan_request(points))]
    started = time.monotonic()
    memory = [(0, runner.graph.memory_mb('VmRSS'), runner.graph.memory_mb('VmHWM'))]
    failed, every = {}, max(1, count // reports)
    for k in range(count):
        service, request = requests[k % len(requests)]
        outcome = runner.run(Case(service, f'repeat {k}', request, 'accept'), 300.0)
        if not (outcome.answered and outcome.success):
            reason = f'{service}: {outcome.message[:80] or "no answer"}'
            failed[reason] = failed.get(reason, 0) + 1
        if (k + 1) % every == 0 or k + 1 == count:
            memory.append((k + 1, runner.graph.memory_mb('VmRSS'), runner.graph.memory_mb('VmHWM')))
    return {'count': count, 'seconds': time.monotonic() - started, 'failed': failed, 'memory': memory}


def worst_case_cloud(points: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """Return ``count`` points on the surface ``points`` samples (a copy of each, jittered by 0.5 mm)."""
    rng = np.random.default_rng(seed)
    picked = points[rng.integers(0, len(points), count)]
    return (picked + rng.normal(scale=0.0005, size=picked.shape)).astype(np.float32)


def worst_case_requests(runner: Runner, points: np.ndarray, hand: str = 'shadowhand',
                        timeout_s: float = 600.0) -> dict:
    """Send the largest request each service accepts; return the answers and every node's peak memory.

    The largest cloud a message may carry (``CloudCheck.max_message_points``; every node downsamples it to
    ``max_points``), the most grasps the sampler makes and physics validates in one call
    (``MAX_GRASPS``, ShadowHand: the most links), and a plan of ``max_candidates`` candidates that are all
    validated (the selector's ``validation`` set to 'all' for it, then back).
    """
    from dexgrasp_msgs.srv import PlanFunctionalGrasp, SampleGrasps, SegmentAffordance, ValidateGrasps
    from dexgrasp_hands.cloud_msgs import CloudCheck
    from dexgrasp_sampler.sampler import MAX_GRASPS
    from .planner import PlanSettings
    count = CloudCheck().max_message_points
    cloud = _plan_request(worst_case_cloud(points, count)).cloud
    answers = []

    def ask(service, name, request):
        outcome = runner.run(Case(service, name, request, 'accept'), timeout_s)
        answers.append({'service': service, 'case': name, 'answered': outcome.answered,
                        'success': outcome.success, 'seconds': outcome.seconds, 'message': outcome.message})
        return outcome
    sampled = ask('sample', f'{MAX_GRASPS} {hand} grasps, {count} points',
                  SampleGrasps.Request(cloud=cloud, hand=hand, num_grasps=MAX_GRASPS, seed=0))
    ask('segment', f'{count} points', SegmentAffordance.Request(cloud=cloud, text='pour'))
    if sampled.success:
        ask('validate', f'{len(sampled.response.grasps.grasps)} {hand} grasps, {count} points',
            ValidateGrasps.Request(cloud=cloud, grasps=sampled.response.grasps))
    candidates = PlanSettings().max_candidates
    if runner.set_selector_parameter('validation', 'all'):
        try:
            ask('plan', f'{candidates} {hand} candidates all validated, {count} points',
                PlanFunctionalGrasp.Request(cloud=cloud, affordance='pour', hand=hand,
                                            num_candidates=candidates, seed=0))
        finally:
            runner.set_selector_parameter('validation', 'best_first')
    return {'points': count, 'answers': answers, 'memory': runner.graph.memory_mb('VmHWM')}


def format_worst_case(result: dict) -> str:
    """Return the worst-case table: each request's answer, then every node's peak against its cap."""
    from dexgrasp_hands.ros_node import MEMORY_CAP_MIB
    lines = ['| largest accepted request | answered | success | s | message |', '|---|---|---|---:|---|']
    for a in result['answers']:
        lines.append(f'| {a["service"]}: {a["case"]} | {a["answered"]} | {a["success"]} | {a["seconds"]:.1f} '
                     f'| {a["message"][:90]} |')
    lines += ['', '| node | peak (VmHWM, node + workers) MiB | cap MiB | within |', '|---|---:|---:|---|']
    for name, megabytes in result['memory'].items():
        cap = MEMORY_CAP_MIB.get(name)
        lines.append(f'| {name} | {megabytes:.0f} | {cap} | {cap is not None and megabytes <= cap} |')
    return '\n'.join(lines)


def _in_frame(grasps, frame_id: str):
    import copy
    grasps = copy.deepcopy(grasps)
    grasps.header.frame_id = frame_id
    for grasp in grasps.grasps:
        grasp.pose.header.frame_id = frame_id
    return grasps


def format_repeated(result: dict) -> str:
    """Return the memory table of ``repeated_requests`` (markdown)."""
    names = list(result['memory'][0][1])
    lines = [f'memory over {result["count"]} requests (sample, segment, validate, plan in turn; '
             f'{result["seconds"]:.0f} s; {sum(result["failed"].values())} failed'
             + (f': {result["failed"]}' if result['failed'] else '')
             + '), MB resident (VmRSS) / peak (VmHWM):',
             '', '| after requests | ' + ' | '.join(names) + ' |', '|---|' + '---|' * len(names)]
    for done, rss, hwm in result['memory']:
        lines.append(f'| {done} | ' + ' | '.join(f'{rss.get(n, 0):.0f} / {hwm.get(n, 0):.0f}' for n in names)
                     + ' |')
    return '\n'.join(lines)


def dead_peer(runner: Runner, points: np.ndarray, sig: int, timeout_s: float = 60.0) -> dict:
    """Stop the physics node with ``sig`` while a plan waits for it; seconds from the signal to the answer."""
    from dexgrasp_msgs.srv import PlanFunctionalGrasp
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    request = PlanFunctionalGrasp.Request(cloud=xyz_to_cloud(points, Header(frame_id='camera')),
                                          affordance='pour', hand='shadowhand', num_candidates=512, seed=1)
    # Best-first validation stops at the first valid batch of 8 (seconds): validate all 512 (minutes) instead.
    runner.set_selector_parameter('validation', 'all')
    try:
        return _kill_mid_validation(runner, request, sig, timeout_s)
    finally:
        runner.set_selector_parameter('validation', 'best_first')


def _kill_mid_validation(runner, request, sig: int, timeout_s: float) -> dict:
    physics = runner.graph.process('physics_node')
    _wait_until_idle(runner, physics.pid, 120.0)        # busy now, it would be killed before our validation
    future = runner.clients['plan'].call_async(request)
    # Sampling 512 ShadowHand grasps takes a while; validating them takes minutes: wait for validation.
    _wait_for_validation(runner, future.done)
    if future.done():
        return {'signal': signal.Signals(sig).name, 'seconds': float('nan'),
                'message': f'answered before the kill: {future.result().message}'}
    workers = _children(physics.pid)
    os.kill(physics.pid, sig)                 # the node only, as a crash would: its workers must follow it
    killed = time.monotonic()
    answered = runner.spin_until(future.done, timeout_s)
    seconds = time.monotonic() - killed
    runner.spin_until(lambda: not any(_alive(pid) for pid in workers), 5.0)
    try:
        physics.wait(timeout=30)
    except subprocess.TimeoutExpired:
        pass
    return {'signal': signal.Signals(sig).name, 'seconds': seconds if answered else float('inf'),
            'message': future.result().message if answered else f'no answer in {timeout_s:.0f} s',
            'workers': len(workers), 'workers_left_after_5_s': sum(_alive(pid) for pid in workers)}


def restart_node(runner: Runner, name: str, timeout_s: float = 300.0) -> None:
    """Start a stopped or killed node again and wait until the graph answers through it."""
    runner.graph.restart(name)
    log = runner.graph.log_path(f'{name}_restarted')
    if not runner.spin_until(lambda: READY_WORDS[name] in log.read_text(), timeout_s):
        raise TimeoutError(f'{name} not ready {timeout_s:.0f} s after its restart: {log.read_text()[-500:]}')
    runner.wait_for_servers(timeout_s)


def _plan_request(points: np.ndarray, hand: str = 'allegro', candidates: int = 8, seed: int = 0):
    from dexgrasp_msgs.srv import PlanFunctionalGrasp
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    cloud = xyz_to_cloud(points, Header(frame_id='camera'))
    return PlanFunctionalGrasp.Request(cloud=cloud, affordance='pour', hand=hand, num_candidates=candidates,
                                       seed=seed)


def _wait_for_validation(runner: Runner, done) -> None:
    """Return once the physics node burns CPU (validating) or ``done()``; sampling comes first."""
    physics = runner.graph.process('physics_node')
    runner.spin_until(done, 2.0)
    runner.spin_until(lambda: done() or _cpu_busy(physics.pid), 60.0)
    runner.spin_until(done, 1.0)


def abandoned_validation(runner: Runner, points: np.ndarray, timeout_s: float = 3.0) -> dict:
    """Let a plan give up on a long validation (its validate_timeout_s); time the next plan.

    The first plan validates all 512 ShadowHand candidates (minutes) with ``validate_timeout_s`` = timeout_s;
    the second, sent as soon as the first failed, is an ordinary best-first plan. Without cancellation it
    queued behind the whole abandoned validation.
    """
    runner.set_selector_parameter('validation', 'all')
    runner.set_selector_parameter('validate_timeout_s', float(timeout_s))
    try:
        first = runner.clients['plan'].call_async(_plan_request(points, 'shadowhand', 512, seed=1))
        runner.spin_until(first.done, 300.0)
    finally:
        runner.set_selector_parameter('validation', 'best_first')
        runner.set_selector_parameter('validate_timeout_s', 120.0)
    started = time.monotonic()
    second = runner.clients['plan'].call_async(_plan_request(points))
    runner.spin_until(second.done, 300.0)
    answer = lambda future: future.result().message if future.done() else 'no answer'  # noqa: E731
    return {'abandoned': answer(first), 'next_plan_s': time.monotonic() - started,
            'next_plan': answer(second), 'next_succeeded': second.done() and second.result().success}


def stopped_validation(runner: Runner, grasps, points: np.ndarray, how: str) -> dict:
    """Stop a 1024-grasp ValidateGrasps call by its ``timeout_s`` (how='timeout') or a cancel by call id.

    Returns the seconds from the stop (the timeout's end, or the cancel) to the answer, and the answer.
    """
    import copy
    from dexgrasp_msgs.srv import ValidateGrasps
    from std_msgs.msg import Header, String
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    from dexgrasp_hands.ros_node import cancel_topic, CANCEL_QOS
    many = copy.deepcopy(grasps)
    many.grasps = [copy.deepcopy(grasps.grasps[i % len(grasps.grasps)]) for i in range(1024)]
    timeout_s = 2.0 if how == 'timeout' else 0.0
    request = ValidateGrasps.Request(cloud=xyz_to_cloud(points, Header(frame_id=grasps.header.frame_id)),
                                     grasps=many, timeout_s=timeout_s, call_id=f'reliability-{how}')
    publisher = runner.node.create_publisher(String, cancel_topic(runner.clients['validate'].srv_name),
                                             CANCEL_QOS)
    try:
        runner.spin_until(lambda: publisher.get_subscription_count() > 0, 10.0)
        future = runner.clients['validate'].call_async(request)
        sent = time.monotonic()
        if how == 'cancel':
            _wait_for_validation(runner, future.done)
            publisher.publish(String(data=request.call_id))
        stop_at = sent + timeout_s if how == 'timeout' else time.monotonic()
        runner.spin_until(future.done, 300.0)
        return {'how': how, 'after_stop_s': time.monotonic() - stop_at,
                'message': future.result().message if future.done() else 'no answer'}
    finally:
        runner.node.destroy_publisher(publisher)


def selector_stopped(runner: Runner, points: np.ndarray, sig: int, stage: str = 'validate') -> dict:
    """Stop the selector with ``sig`` while an action goal waits on physics; return what the client saw.

    SIGINT/SIGTERM: the goal's status and message and the seconds to them. SIGKILL (no answer possible):
    the seconds until the client sees the action server gone. ``stage`` 'sample': the signal comes while
    the goal waits for the sampler instead. The selector is started again afterwards.
    """
    from dexgrasp_msgs.action import PlanFunctionalGrasp as PlanAction
    runner.set_selector_parameter('validation', 'all')
    # A killed selector cannot cancel its validation: physics stops it only at the timeout_s it was sent.
    runner.set_selector_parameter('validate_timeout_s', ORPHAN_TIMEOUT_S)
    _wait_until_idle(runner, runner.graph.process('physics_node').pid, 120.0)   # then busy = our validation
    request = _plan_request(points, 'shadowhand', 512, seed=2)
    goal = runner.action.send_goal_async(PlanAction.Goal(cloud=request.cloud, affordance=request.affordance,
                                                         hand=request.hand, num_candidates=512, seed=2))
    runner.spin_until(goal.done, 30.0)
    result = goal.result().get_result_async()
    if stage == 'validate':
        _wait_for_validation(runner, result.done)
    else:
        runner.spin_until(result.done, 0.5)           # 512 ShadowHand grasps take seconds to sample
    selector = runner.graph.process('selector_node')
    os.kill(selector.pid, sig)
    stopped = time.monotonic()
    if sig == signal.SIGKILL:
        gone = runner.spin_until(lambda: not runner.action.server_is_ready(), 60.0)
        outcome = {'seconds': time.monotonic() - stopped if gone else float('inf'),
                   'status': 'server gone' if gone else 'server still listed after 60 s', 'message': ''}
    else:
        answered = runner.spin_until(result.done, 60.0)
        response = result.result() if answered else None
        outcome = {'seconds': time.monotonic() - stopped if answered else float('inf'),
                   'status': _GOAL_STATUS.get(response.status, str(response.status)) if answered else 'none',
                   'message': response.result.message if answered else 'no answer in 60 s'}
    selector.wait(timeout=30)
    restart_node(runner, 'selector_node')           # with the default parameters
    _wait_until_idle(runner, runner.graph.process('physics_node').pid, ORPHAN_TIMEOUT_S + 60.0)
    return dict(outcome, signal=signal.Signals(sig).name)


def _wait_until_idle(runner: Runner, pid: int, timeout_s: float) -> bool:
    """Spin until a process (and its children) stops burning CPU; False if it still does after timeout_s."""
    return runner.spin_until(lambda: not _cpu_busy(pid), timeout_s)


_GOAL_STATUS = {4: 'SUCCEEDED', 5: 'CANCELED', 6: 'ABORTED'}
ORPHAN_TIMEOUT_S = 10.0     # validate_timeout_s while the selector is killed: its validation ends by then


def busy_peer_stopped(runner: Runner, points: np.ndarray, grasps, sig: int, wait_s: float = 3.0) -> dict:
    """Stop physics with ``sig`` while a plan waits in its queue behind another caller's long validation.

    The plan's first call to a (re)started physics node is a handshake probe, which a busy node answers only
    when it is free: the stage must still fail once the node has gone.
    """
    import copy
    from dexgrasp_msgs.srv import ValidateGrasps
    many = copy.deepcopy(grasps)
    many.grasps = [copy.deepcopy(grasps.grasps[i % len(grasps.grasps)]) for i in range(1024)]
    busy = runner.clients['validate'].call_async(ValidateGrasps.Request(
        cloud=_plan_request(points).cloud, grasps=_in_frame(many, 'camera'), timeout_s=120.0))
    _wait_for_validation(runner, busy.done)
    plan = runner.clients['plan'].call_async(_plan_request(points, seed=3))
    runner.spin_until(plan.done, wait_s)             # sampled and segmented by now, waiting on physics
    physics = runner.graph.process('physics_node')
    os.kill(physics.pid, sig)
    killed = time.monotonic()
    answered = runner.spin_until(plan.done, 60.0)
    seconds = time.monotonic() - killed
    physics.wait(timeout=30)
    return {'signal': signal.Signals(sig).name, 'seconds': seconds if answered else float('inf'),
            'message': plan.result().message if answered else 'no answer in 60 s'}


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state != 'Z'


def _cpu_busy(pid: int) -> bool:
    """Whether a process (or one of its children) is burning CPU right now (validating)."""
    def ticks():
        total = 0
        for process_id in [pid] + _children(pid):
            try:
                fields = Path(f'/proc/{process_id}/stat').read_text().rsplit(')', 1)[1].split()
                total += int(fields[11]) + int(fields[12])
            except (FileNotFoundError, IndexError, ValueError):
                continue
        return total
    first = ticks()
    time.sleep(0.3)
    return ticks() - first >= 15          # >= half a core over 0.3 s (100 ticks/s)


def _children(pid: int) -> list:
    try:
        out = subprocess.run(['ps', '-o', 'pid=', '--ppid', str(pid)], capture_output=True, text=True).stdout
    except OSError:
        return []
    kids = [int(p) for p in out.split()]
    return kids + [g for k in kids for g in _children(k)]


def peak_memory_mb(pid: int, field: str = 'VmHWM') -> float:
    """Peak (VmHWM) or current (``field='VmRSS'``) resident memory of a process and its children, MB."""
    total = 0.0
    for process_id in [pid] + _children(pid):
        try:
            for line in Path(f'/proc/{process_id}/status').read_text().splitlines():
                if line.startswith(f'{field}:'):
                    total += float(line.split()[1]) / 1024
        except FileNotFoundError:
            continue
    return total


def summarize(outcomes: list) -> dict:
    """Per service: tried / answered / crashes / hangs / wrong answers."""
    table = {}
    for outcome in outcomes:
        row = table.setdefault(outcome.case.service, {'tried': 0, 'answered': 0, 'crashes': 0, 'hangs': 0,
                                                      'wrong': 0, 'slowest_s': 0.0, 'wrong_cases': []})
        row['tried'] += 1
        row['answered'] += outcome.answered
        row['crashes'] += bool(outcome.crashed) and not outcome.answered
        row['hangs'] += not outcome.answered and not outcome.crashed
        if outcome.wrong:
            row['wrong'] += 1
            row['wrong_cases'].append(f'{outcome.case.name}: {outcome.wrong}: {outcome.message[:100]}')
        if outcome.seconds >= row['slowest_s']:
            row['slowest_s'], row['slowest_case'] = outcome.seconds, outcome.case.name
    return table


class RunningGraph:
    """The four nodes of ``graph.Graph`` with access to each process and its log."""

    def __init__(self, log_dir: Path, physics_workers: int = 2):
        """Start them (physics with ``physics_workers`` simulation processes)."""
        from .graph import Graph
        self.log_dir = log_dir
        self._extra = {'physics_node': ['-p', f'workers:={physics_workers}']}
        self._graph = Graph.start(log_dir, self._extra)

    def restart(self, name: str) -> None:
        """Start node ``name`` again (after it was stopped or killed), its log in ``<name>_restarted.log``."""
        from .graph import NAMESPACE, NODES, node_executable, stop_process
        package = dict((executable, package) for package, executable in NODES)[name]
        stop_process(self.process(name), 30.0)  # a check that failed before its kill leaves the old one up
        arguments = [str(node_executable(package, name)), '--ros-args', '-r', f'__ns:={NAMESPACE}']
        arguments += self._extra.get(name, [])
        log = open(self.log_dir / f'{name}_restarted.log', 'w')
        process = subprocess.Popen(arguments, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self._graph.processes = [(node, process, log) if node == name else (node, old, old_log)
                                 for node, old, old_log in self._graph.processes]

    def dead(self) -> list:
        """Names of nodes that exited."""
        return self._graph.dead()

    def process(self, name: str):
        """Return the Popen of one node."""
        return next(process for node, process, _ in self._graph.processes if node == name)

    def log_path(self, name: str) -> Path:
        """Return the log file of one node."""
        return self.log_dir / f'{name}.log'

    def memory_mb(self, field: str = 'VmHWM') -> dict:
        """Peak (or current, ``field='VmRSS'``) resident memory of every node with its workers, MB."""
        return {name: peak_memory_mb(process.pid, field) for name, process, _ in self._graph.processes
                if process.poll() is None}

    def stop(self) -> None:
        """Stop every node."""
        self._graph.stop()


def format_table(table: dict, concurrency: dict, peers: list, memory: dict, load: dict | None = None) -> str:
    """Return the benchmark's printout (markdown)."""
    lines = ['| target | cases tried | answered | crashes | hangs | wrong answers '
             '| slowest answer (s, case) |',
             '|---|---|---|---|---|---|---|']
    for service in ('sample', 'segment', 'validate', 'plan', 'action'):
        if service in table:
            row = table[service]
            lines.append(f'| {service} | {row["tried"]} | {row["answered"]} | {row["crashes"]} '
                         f'| {row["hangs"]} | {row["wrong"]} | {row["slowest_s"]:.2f} '
                         f'({row.get("slowest_case", "")}) |')
    total = {key: sum(row[key] for row in table.values())
             for key in ('tried', 'answered', 'crashes', 'hangs', 'wrong')}
    lines.append(f'| **all** | {total["tried"]} | {total["answered"]} | {total["crashes"]} '
                 f'| {total["hangs"]} | {total["wrong"]} | |')
    for row in table.values():
        lines += [f'  wrong: {text}' for text in row['wrong_cases']]
    if concurrency:
        c = concurrency
        lines += ['', f'concurrency: {c["answered"]}/{c["sent"]} concurrent plans answered ({c["planned"]} '
                      f'planned, {c["succeeded"]} succeeded, {c["busy"]} refused busy within '
                      f'{c["busy_slowest_s"]:.2f} s; all answered within {c["slowest_s"]:.1f} s; '
                      f'{c["mixed"]} mixed up)']
        lines += [f'  answer: {message}' for message in concurrency['messages']]
    if load:
        w = load
        lines.append(f'steady load: {w["sent"]} plans, one every {w["period_s"]:g} s: {w["answered"]} '
                     f'answered ({w["succeeded"]} succeeded, {w["busy"]} busy), p50 {w["p50_s"]:.1f} s, p95 '
                     f'{w["p95_s"]:.1f} s (first half {w["p95_first_half_s"]:.1f} s, second half '
                     f'{w["p95_second_half_s"]:.1f} s); false alarms of a lost peer: '
                     f'{w["peer_false_alarms"]}')
        lines.append(f'  p95 per {w["window_s"]:g} s: '
                     + ', '.join(f'{value:.1f}' for value in w['p95_per_window_s']) + ' s')
        lines += [f'  failed: {message}' for message in w['failures']]
    for peer in peers:
        lines.append(f'dead peer ({peer["signal"]} to physics_node mid-validation): answered after '
                     f'{peer["seconds"]:.2f} s: {peer["message"][:200]}; its simulation workers still '
                     f'running 5 s later: {peer.get("workers_left_after_5_s", "?")} of '
                     f'{peer.get("workers", "?")}')
    if memory:
        lines += ['', 'peak memory (VmHWM, node + workers): '
                  + ', '.join(f'{name} {mb:.0f} MB' for name, mb in memory.items())]
    return '\n'.join(lines)


def run_faults(runner: Runner, points: np.ndarray, grasps) -> list:
    """Run the abandoned-work and selector-restart scenarios; return one line each."""
    lines = []
    for how in ('timeout', 'cancel'):
        r = stopped_validation(runner, grasps, points, how)
        lines.append(f'1024-grasp validation stopped by {how}: answered {r["after_stop_s"]:.2f} s after the '
                     f'stop: {r["message"]}')
    r = abandoned_validation(runner, points)
    lines.append(f'plan after one that gave up on physics (validate_timeout_s 3 s, 512 ShadowHand grasps): '
                 f'{"succeeded" if r["next_succeeded"] else "failed"} in {r["next_plan_s"]:.1f} s; '
                 'the first: '
                 f'{r["abandoned"][:120]}')
    for sig in (signal.SIGTERM, signal.SIGKILL):
        r = selector_stopped(runner, points, sig)
        lines.append(f'selector {r["signal"]} with an action goal open: {r["status"]} after '
                     f'{r["seconds"]:.2f} s {r["message"][:120]}')
    return lines


def parse_args(argv=None):
    """Command line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--log-dir', type=Path, default=Path('out/reliability_logs'))
    parser.add_argument('--case-timeout', type=float, default=60.0, help='seconds before a case is a hang')
    parser.add_argument('--concurrent', type=int, default=32)
    parser.add_argument('--services', default='sample,segment,validate,plan,action')
    parser.add_argument('--no-dead-peer', action='store_true')
    parser.add_argument('--dds-lease', action='store_true',
                        help="run the nodes with Fast DDS's own 20 s participant lease instead of the 1 s "
                             'one dexgrasp_hands.ros_node gives them (DEXGRASP_PEER_LEASE=dds)')
    parser.add_argument('--load-period', type=float, default=1.0, help='seconds between steady-load plans')
    parser.add_argument('--load-duration', type=float, default=120.0, help='seconds of steady load; 0: none')
    parser.add_argument('--kill-timeout', type=float, default=150.0,
                        help='seconds to wait for the answer after SIGKILL of the physics node')
    parser.add_argument('--startup-timeout', type=float, default=300.0)
    parser.add_argument('--repeat', type=int, default=0,
                        help='good requests sent one after the other (sample, segment, validate, plan in '
                             'turn) with every node\'s memory before and after: 1000 for the memory check')
    parser.add_argument('--worst-case', action='store_true',
                        help='also: the largest request each service accepts (the largest cloud, the most '
                             'grasps and candidates), then every node\'s peak memory against its cap')
    parser.add_argument('--faults', action='store_true',
                        help='also: validations stopped by timeout and cancel, a plan after an abandoned '
                             'one, the selector stopped (SIGTERM) and killed')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    """Run the benchmark and print its table."""
    from .graph import example_cloud_path
    args = parse_args(argv)
    points = np.load(example_cloud_path())['points']
    if args.dds_lease:
        from dexgrasp_hands.ros_node import PEER_LEASE_SWITCH
        os.environ[PEER_LEASE_SWITCH] = 'dds'
    graph = RunningGraph(args.log_dir)
    runner = None
    try:
        runner = Runner(graph)
        runner.wait_for_servers(args.startup_timeout)
        grasps = sample_good_grasps(runner, points)
        services = set(args.services.split(','))
        cases = [case for case in corpus(points, grasps) if case.service in services]
        started = time.monotonic()
        resident = [('start', graph.memory_mb('VmRSS'))]
        outcomes = run_corpus(runner, cases, args.case_timeout)
        resident.append((f'after {len(cases)} corpus cases', graph.memory_mb('VmRSS')))
        print(f'corpus: {len(cases)} cases in {time.monotonic() - started:.0f} s', flush=True)
        concurrency = concurrent_plans(runner, points, args.concurrent, 600.0) if args.concurrent else {}
        load = steady_load(runner, points, args.load_period, args.load_duration) if args.load_duration else {}
        if load:
            resident.append((f'after {load["sent"]} more plans', graph.memory_mb('VmRSS')))
        repeated = repeated_requests(runner, points, grasps, args.repeat) if args.repeat else {}
        worst = worst_case_requests(runner, points) if args.worst_case else {}
        memory = graph.memory_mb()
        faults = run_faults(runner, points, grasps) if args.faults else []
        peers = []
        if not args.no_dead_peer:
            peers.append(dead_peer(runner, points, signal.SIGINT))
            restart_node(runner, 'physics_node')
            peers.append(dead_peer(runner, points, signal.SIGKILL, timeout_s=args.kill_timeout))
            restart_node(runner, 'physics_node')
        print(format_table(summarize(outcomes), concurrency, peers, memory, load))
        for line in faults:
            print(line)
        if repeated:
            print(format_repeated(repeated))
        if worst:
            print(format_worst_case(worst))
        for when, megabytes in resident:
            print(f'resident memory {when}: '
                  + ', '.join(f'{name} {mb:.0f} MB' for name, mb in megabytes.items()))
    finally:
        if runner is not None:
            runner.close()
        graph.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
