"""run_graph: start the four DexGrasp nodes as separate processes, ask for one functional grasp, stop them.

The nodes are the installed executables (``<prefix>/lib/<package>/<node>``, exactly what ``ros2 run``
starts), in namespace ``/dexgrasp`` (``--ros-args -r __ns:=/dexgrasp``) as the launch file puts them; on a
full ROS 2 install the same graph comes up with ``ros2 launch dexgrasp_selector dexgrasp.launch.py``.
Example::

    run_graph --affordance pour --hand allegro --out out/plan.png
"""
import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix
import numpy as np

from dexgrasp_hands.assets import package_file

NODES = (('dexgrasp_sampler', 'sampler_node'), ('dexgrasp_physics', 'physics_node'),
         ('dexgrasp_affordance', 'affordance_node'), ('dexgrasp_selector', 'selector_node'))
NAMESPACE = '/dexgrasp'              # the launch file's default namespace
SERVICE_NAMES = ('sample_grasps', 'validate_grasps', 'segment_affordance', 'plan_functional_grasp')
PLAN_SERVICE = 'plan_functional_grasp'


def services_in(namespace: str) -> tuple:
    """Return the graph's service names in ``namespace`` ('/robot1' -> '/robot1/sample_grasps', ...)."""
    return tuple(f'{namespace.rstrip("/")}/{name}' for name in SERVICE_NAMES)


SERVICES = services_in(NAMESPACE)


def node_executable(package: str, executable: str) -> Path:
    """Return where ``ros2 run package executable`` would look, or raise naming what is missing."""
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is missing: build the workspace (scripts/bootstrap.sh)')
    return path


def example_cloud_path() -> Path:
    """Return the shipped example cloud: a procedural mug (our own object, not third-party data)."""
    return package_file('dexgrasp_selector', 'examples/mug.npz', Path(__file__).resolve().parents[1])


@dataclass
class Graph:
    """The running node processes."""

    processes: list

    @classmethod
    def start(cls, log_dir: Path, extra_args: dict | None = None, namespace: str = NAMESPACE) -> 'Graph':
        """Start every node in ``namespace`` with its output in ``log_dir/<node>.log``.

        ``extra_args[executable]`` are more ``--ros-args`` arguments of that node (``-p name:=value``...).
        """
        log_dir.mkdir(parents=True, exist_ok=True)
        processes = []
        for package, executable in NODES:
            arguments = [str(node_executable(package, executable)), '--ros-args', '-r', f'__ns:={namespace}']
            extra = list((extra_args or {}).get(executable, []))
            arguments += extra[1:] if extra[:1] == ['--ros-args'] else extra
            log = open(log_dir / f'{executable}.log', 'w')
            processes.append((executable, subprocess.Popen(arguments, stdout=log, stderr=subprocess.STDOUT,
                                                           start_new_session=True), log))
        return cls(processes)

    def dead(self) -> list:
        """Names of nodes that exited."""
        return [name for name, process, _ in self.processes if process.poll() is not None]

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGINT every node (rclpy shuts down cleanly on it), then SIGKILL whatever is left."""
        for _, process, _ in self.processes:
            _interrupt(process)
        deadline = time.monotonic() + timeout_s
        for _, process, log in self.processes:
            _reap(process, deadline - time.monotonic())
            log.close()


def stop_process(process, timeout_s: float = 10.0) -> None:
    """Stop one node's process group as ``Graph.stop`` does: SIGINT, SIGKILL after ``timeout_s``."""
    _interrupt(process)
    _reap(process, timeout_s)


def _interrupt(process) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGINT)


def _reap(process, timeout_s: float) -> None:
    try:
        process.wait(timeout=max(0.1, timeout_s))
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def wait_for_services(node, services, timeout_s: float, graph: Graph) -> None:
    """Block until every service has a server, or raise naming the missing ones."""
    import rclpy
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        known = {name for name, _ in node.get_service_names_and_types()}
        missing = [service for service in services if service not in known]
        if not missing:
            return
        if graph.dead():
            raise RuntimeError(f'node(s) exited during start-up: {graph.dead()} (see their logs)')
        rclpy.spin_once(node, timeout_sec=0.2)
    raise TimeoutError(f'services not up after {timeout_s:.0f} s: {missing}')


def plan_once(node, cloud_points: np.ndarray, frame_id: str, affordance: str, hand: str, candidates: int,
              seed: int, timeout_s: float, namespace: str = NAMESPACE):
    """Call ``<namespace>/plan_functional_grasp`` once and return the response."""
    import rclpy
    from dexgrasp_msgs.srv import PlanFunctionalGrasp
    from std_msgs.msg import Header
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    service = f'{namespace.rstrip("/")}/{PLAN_SERVICE}'
    client = _plan_client(node, PlanFunctionalGrasp, service, timeout_s)
    header = Header(frame_id=frame_id, stamp=node.get_clock().now().to_msg())
    request = PlanFunctionalGrasp.Request(cloud=xyz_to_cloud(cloud_points, header), affordance=affordance,
                                          hand=hand, num_candidates=candidates, seed=seed)
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if not future.done():
        raise TimeoutError(f'no answer from {service} within {timeout_s:.0f} s')
    return future.result()


def _plan_client(node, service_type, service: str, timeout_s: float):
    """Return the node's client of ``service``, made and matched with its server once.

    A robot's client lives as long as its node; a client made per call pays DDS matching with the server
    (0.1-0.4 s here) in every plan, which is not the planner's time.
    """
    clients = node.__dict__.setdefault('_dexgrasp_plan_clients', {})
    if service not in clients:
        client = node.create_client(service_type, service)
        if not client.wait_for_service(timeout_sec=timeout_s):
            node.destroy_client(client)
            raise TimeoutError(f'no server of {service} within {timeout_s:.0f} s')
        clients[service] = client
    return clients[service]


def describe(response) -> str:
    """Human-readable summary of a plan response."""
    if not response.success:
        return f'plan failed: {response.message}'
    best = response.best_grasp
    pose = best.pose.pose
    joints = ', '.join(f'{n}={p:.2f}' for n, p in zip(best.posture.name, best.posture.position))
    quality = best.quality
    timings = ', '.join(f'{t.stage} {t.seconds:.2f} s' for t in response.timings)
    return '\n'.join([
        f'{response.message}',
        f'hand {best.hand_name} (class {best.hand_class}) in frame {best.pose.header.frame_id!r}',
        f'position [m]: {pose.position.x:.3f} {pose.position.y:.3f} {pose.position.z:.3f}; '
        f'orientation (xyzw): {pose.orientation.x:.3f} {pose.orientation.y:.3f} {pose.orientation.z:.3f} '
        f'{pose.orientation.w:.3f}',
        f'joints [rad]: {joints}',
        f'physics: valid={quality.physics_valid} max displacement '
        f'{max(quality.displacement_m, default=0) * 1000:.1f} mm, '
        f'penetration {quality.max_penetration_m * 1000:.1f} mm',
        f'function: task {response.affordance_map.task or "-"}; {quality.contact_points} contact points, '
        f'{quality.hold_contact_points} on hold parts, {quality.free_points_touched} free points within the '
        f'margin; distance to the target region {quality.affordance_distance_m * 1000:.1f} mm',
        f'{len(response.candidates.grasps)} valid candidates; timings: {timings}',
    ])


def _posed_hand(response, surface_points: int = 512) -> tuple:
    """(HandModel, joint config (1, D)) of the response's chosen grasp."""
    from dexgrasp_hands.grasp_msgs import msg_to_grasp_set
    from dexgrasp_hands.hand_model import HandModel
    from dexgrasp_msgs.msg import GraspArray
    model = HandModel(response.best_grasp.hand_name, n_surface_points=surface_points)
    grasps = msg_to_grasp_set(GraspArray(grasps=[response.best_grasp]), model.joint_names)
    return model, model.config_from_grasp_set(grasps)


def true_parts_note(response, cloud_points: np.ndarray, part_labels: np.ndarray, viewpoint=None) -> str:
    """Say how the chosen grasp sits on the cloud's true parts (an example's ``part_labels``).

    The functional judge's contact rule (aligned distance where the hand faces the surface) and the
    selector's free margin, on the truth instead of the network's parts;
    ``viewpoint``: the camera of a single view (its normals face it, as the selector's do).
    """
    from dexgrasp_hands.objects import estimate_normals
    from dexgrasp_selector.selection import contact_regions, FACING_COS, free_points_touched, SelectionConfig
    model, config = _posed_hand(response)
    posed = model.surface_cloud(config)
    hand, hand_normals = posed.points.numpy(), posed.normals.numpy()
    normals = estimate_normals(cloud_points, viewpoint=viewpoint)
    rules = SelectionConfig(facing_cos=FACING_COS)       # contact as the functional judge counts it
    contact = contact_regions(cloud_points, normals, hand, rules, hand_normals)[0]
    task = response.affordance_map
    hold = np.isin(part_labels, list(task.hold_labels))
    free = np.isin(part_labels, list(task.free_labels))
    touched = free_points_touched(cloud_points[free], hand, rules.free_margin_m, normals[free],
                                  rules.aligned_gamma, hand_normals, rules.facing_cos)[0]
    labels, counts = np.unique(part_labels[contact], return_counts=True)
    parts = ', '.join(f'{label} {n}' for label, n in zip(labels, counts))
    return (f'on the true parts: {int(contact[hold].sum())} of {int(contact.sum())} contact points on hold '
            f'parts ({parts or "none"}), {int(touched)} true free points within the margin')


def true_mesh_note(response, mesh_vertices: np.ndarray, mesh_faces: np.ndarray) -> str:
    """Say whether the chosen grasp also holds on the true mesh (an example's ``mesh_vertices``/``faces``).

    Physics judged the grasp on the collision model of the cloud (issue 26); this judges the returned
    grasp again with the same protocol on the real object, in the cloud's frame: the refinement closes the
    fingers on the true surface, then the six pulls.
    """
    import trimesh
    from dexgrasp_hands.grasp_msgs import msg_to_grasp_set
    from dexgrasp_msgs.msg import GraspArray
    from dexgrasp_physics.validator import PhysicsValidator
    validator = PhysicsValidator(workers=1)
    try:
        model = validator.hand_model(response.best_grasp.hand_name)
        grasps = msg_to_grasp_set(GraspArray(grasps=[response.best_grasp]), model.joint_names)
        target = validator.prepare_object(mesh=trimesh.Trimesh(mesh_vertices, mesh_faces, process=False))
        judged, _ = validator.validate(grasps, target)
    finally:
        validator.close()
    depth_mm = 1000 * float(judged.extras['penetration_m'][0])
    if judged.extras['valid'][0]:
        return f'on the true mesh: holds (penetration {depth_mm:.1f} mm)'
    return f'on the true mesh: FAILS ({judged.extras["failure_reason"][0]}; penetration {depth_mm:.1f} mm)'


def render_plan(response, cloud_points: np.ndarray, path: Path) -> None:
    """PNG: the task's hold (green) and free (red) regions beside the chosen grasp on them.

    A map without task fields (an older affordance node) is drawn as the paper's affordance heat map.
    """
    from dexgrasp_hands import render
    from dexgrasp_hands.cloud_msgs import cloud_to_fields
    model, config = _posed_hand(response)
    affordance = response.affordance_map
    fields = cloud_to_fields(affordance.cloud)
    map_points = np.stack([fields['x'], fields['y'], fields['z']], axis=-1)
    figure, (map_axis, grasp_axis) = render.new_figure(2, panel_size=5.0)
    quality = response.best_grasp.quality
    if 'hold' in fields:
        free = np.asarray(fields['free']) >= affordance.task_threshold
        hold = (np.asarray(fields['hold']) >= affordance.task_threshold) & ~free
        colours = np.where(free[:, None], [[0.85, 0.15, 0.15]],
                           np.where(hold[:, None], [[0.2, 0.65, 0.2]], [[0.7, 0.7, 0.7]]))
        map_axis.scatter(*map_points.T, c=colours, s=3)
        understood = f'"{affordance.label}" -> task {affordance.task} ({affordance.task_similarity:.2f})'
        map_axis.set_title(f'{understood}\n'
                           f'hold {", ".join(affordance.hold_labels)} (green); keep free '
                           f'{", ".join(affordance.free_labels) or "nothing"} (red)', fontsize=8)
        render.draw_hand(grasp_axis, model, config, object_points=map_points[~(hold | free)],
                         show_points=False,
                         title=f'best grasp: {model.spec.display_name}; {quality.hold_contact_points} of '
                               f'{quality.contact_points} contacts on hold parts, '
                               f'{quality.free_points_touched} free points within the margin')
        grasp_axis.scatter(*map_points[hold].T, c=[[0.2, 0.65, 0.2]], s=2, depthshade=False)
        grasp_axis.scatter(*map_points[free].T, c=[[0.85, 0.15, 0.15]], s=2, depthshade=False)
    else:
        scores = np.asarray(fields['score'])
        map_axis.scatter(*map_points.T, c=scores, cmap='coolwarm', vmin=0, vmax=1, s=3)
        map_axis.set_title(f'affordance "{affordance.label}" (threshold {affordance.threshold:.2f})',
                           fontsize=9)
        render.draw_hand(grasp_axis, model, config, object_points=cloud_points, show_points=False,
                         highlight=map_points[scores >= affordance.threshold],
                         title=f'best grasp: {model.spec.display_name} (black: affordance region), distance '
                               f'{quality.affordance_distance_m * 1000:.1f} mm')
    render.set_equal_axes(map_axis, map_points)
    render.save_figure(figure, path)


def parse_args(argv=None):
    """Parse the command line."""
    parser = argparse.ArgumentParser(prog='run_graph', description=__doc__.split('\n')[0])
    parser.add_argument('--affordance', default='pour')
    parser.add_argument('--hand', default='allegro')
    parser.add_argument('--candidates', type=int, default=256,
                        help='grasps to sample (best-first validates a few of them)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--cloud', type=Path,
                        help='an .npz with "points" (N, 3), optionally "part_labels" (N,) and the true mesh '
                             '("mesh_vertices", "mesh_faces", same frame) to check the plan on; default: '
                             'the shipped mug')
    parser.add_argument('--frame', default='object', help='frame_id of the cloud')
    parser.add_argument('--single-view', action='store_true',
                        help='the cloud is one depth view in its frame, the camera at its origin (physics, '
                             'affordance and selector get single_view:=true, as the launch argument sets)')
    parser.add_argument('--out', type=Path, default=Path('out/plan.png'))
    parser.add_argument('--logs', type=Path, default=Path('out/graph_logs'))
    parser.add_argument('--startup-timeout', type=float, default=120.0)
    parser.add_argument('--plan-timeout', type=float, default=300.0)
    return parser.parse_args(argv)


def single_view_args() -> dict:
    """Return the ``--ros-args`` that tell the nodes reading it that the cloud is one camera view."""
    return {executable: ['-p', 'single_view:=true']
            for executable in ('physics_node', 'affordance_node', 'selector_node')}


def main(argv=None) -> int:
    """Start the graph, plan once, print and draw the result, stop the graph."""
    args = parse_args(argv)
    import rclpy
    from dexgrasp_hands.cloud_msgs import viewpoint_of
    cloud_path = args.cloud or example_cloud_path()
    example = np.load(cloud_path)
    cloud_points = example['points'].astype(np.float32)
    graph = Graph.start(args.logs, single_view_args() if args.single_view else None)
    rclpy.init()
    node = rclpy.create_node('dexgrasp_run_graph')
    try:
        names = ', '.join(name for name, _, _ in graph.processes)
        print(f'started {names}; logs in {args.logs}/', flush=True)
        wait_for_services(node, SERVICES, args.startup_timeout, graph)
        print(f'asking for a {args.hand} grasp of {cloud_path.name} ({len(cloud_points)} points) '
              f'for {args.affordance!r}', flush=True)
        response = plan_once(node, cloud_points, args.frame, args.affordance, args.hand, args.candidates,
                             args.seed, args.plan_timeout)
        print(describe(response))
        if response.success and 'part_labels' in example and response.affordance_map.task:
            print(true_parts_note(response, cloud_points, example['part_labels'],
                                  viewpoint_of(args.single_view)))
        if response.success and 'mesh_vertices' in example:
            print(true_mesh_note(response, example['mesh_vertices'], example['mesh_faces']), flush=True)
        if response.success:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            render_plan(response, cloud_points, args.out)
            print(f'wrote {args.out}')
        return 0 if response.success else 1
    except (TimeoutError, RuntimeError, FileNotFoundError) as error:
        print(f'run_graph: {error}', file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        graph.stop()
        print('graph stopped', flush=True)


if __name__ == '__main__':
    sys.exit(main())
