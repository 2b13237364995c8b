"""The four installed executables as processes: start-up refusals, and shutdown the way `ros2 launch` does it.

A bad parameter value at start-up ends the process with one line naming the parameter and what it accepts
(exit code 2, no traceback). SIGINT twice in quick succession (the terminal's Ctrl-C to the process group,
then the one launch forwards) stops a node within 2 s with exit code 0 and no traceback; physics_node's
simulation workers go with it; they also go when the node is killed with SIGKILL: they watch their parent.
"""
import os
from pathlib import Path
import signal
import subprocess
import time

import numpy as np
import pytest

from dexgrasp_selector.graph import node_executable
from ros_harness import NodeProcess, RosClient

DOMAIN_ID = 74
NAMESPACE = '/dexgrasp'
SHUTDOWN_LIMIT_S = 2.0
# Workers of a SIGKILLed node end by themselves (they watch their parent every 0.2 s), but one still importing
# MuJoCo when the node died acts only once its imports are done: seconds on a loaded machine. Generous on
# purpose: the bug this guards against is workers that never go (they used to, when started that late).
KILLED_WORKERS_LIMIT_S = 60.0
PACKAGES = {'sampler_node': 'dexgrasp_sampler', 'physics_node': 'dexgrasp_physics',
            'affordance_node': 'dexgrasp_affordance', 'selector_node': 'dexgrasp_selector'}
READY_WORDS = {'sampler_node': 'ready:', 'physics_node': 'serving', 'affordance_node': 'serving',
               'selector_node': 'ready:'}


@pytest.mark.parametrize('executable, parameter, value, words', [
    ('sampler_node', 'hand', 'foo_hand', 'expected one of ezgripper, barrett, robotiq_3finger, allegro'),
    ('sampler_node', 'num_grasps', '0', '1..1024'),
    ('physics_node', 'protocol', 'moon', "expected one of ['paper', 'strict']"),
    ('physics_node', 'workers', '-1', 'expected >= 0'),
    ('affordance_node', 'text_mode', 'telepathy', "expected one of ('nearest', 'open')"),
    ('affordance_node', 'threshold', '2.0', 'Min: 0.0, Max: 1.0'),
    ('selector_node', 'hand', 'foo_hand', 'expected one of ezgripper, barrett, robotiq_3finger, allegro'),
    ('selector_node', 'num_candidates', '0', 'Min: 1, Max: 100000'),
    ('selector_node', 'num_candidates', 'many', "expecting type 'INTEGER'"),
])
def test_a_bad_start_up_parameter_is_one_line_and_exit_code_2(executable, parameter, value, words):
    command = [str(node_executable(PACKAGES[executable], executable)), '--ros-args', '-p',
               f'{parameter}:={value}']
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert len(lines) == 1 and 'Traceback' not in done.stderr + done.stdout, done.stderr
    assert lines[0].startswith(f"{executable}: parameter '{parameter}': ") and words in lines[0], lines[0]


def _descendants(pid: int) -> list:
    found = []
    for task in Path(f'/proc/{pid}/task').glob('*'):
        try:
            children = (task / 'children').read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            found += [child] + _descendants(child)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def _wait_gone(pids, limit_s: float, grace_s: float = 3.0) -> float:
    """Poll until every pid is gone or ``limit_s + grace_s`` passed; return the seconds waited."""
    started = time.monotonic()
    while any(_alive(pid) for pid in pids) and time.monotonic() - started < limit_s + grace_s:
        time.sleep(0.02)
    return time.monotonic() - started


def _start(executable: str, log_path: Path, parameters=None) -> NodeProcess:
    node = NodeProcess(PACKAGES[executable], executable, DOMAIN_ID, parameters, log_path, NAMESPACE)
    deadline = time.monotonic() + 180.0
    while READY_WORDS[executable] not in log_path.read_text():
        assert node.process.poll() is None, f'{executable} exited: {log_path.read_text()}'
        assert time.monotonic() < deadline, f'{executable} not ready: {log_path.read_text()}'
        time.sleep(0.2)
    return node


def _interrupt_twice(process: subprocess.Popen) -> None:
    """Send what Ctrl-C on `ros2 launch` sends: SIGINT to the process group, then launch's own SIGINT."""
    os.killpg(process.pid, signal.SIGINT)
    time.sleep(0.05)
    if process.poll() is None:
        os.kill(process.pid, signal.SIGINT)


def _assert_clean_exit(node: NodeProcess, pids: list, log_path: Path) -> None:
    elapsed = _wait_gone(pids, SHUTDOWN_LIMIT_S)
    code = node.process.wait(timeout=5.0)
    node.stop()
    log = log_path.read_text()
    assert code == 0, (code, log)
    assert 'Traceback' not in log and 'KeyboardInterrupt' not in log, log
    assert elapsed < SHUTDOWN_LIMIT_S, f'still running {elapsed:.2f} s after the first SIGINT'


@pytest.mark.parametrize('executable', list(PACKAGES))
def test_sigint_twice_stops_a_node_cleanly_within_2_s(executable, tmp_path):
    log_path = tmp_path / f'{executable}.log'
    node = _start(executable, log_path)
    pids = [node.process.pid] + _descendants(node.process.pid)
    _interrupt_twice(node.process)
    _assert_clean_exit(node, pids, log_path)


def _validate_to_start_workers(client: RosClient) -> None:
    """Send a ValidateGrasps request with several grasps: the pool starts its worker processes for it."""
    import trimesh
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    from dexgrasp_hands.grasp_msgs import grasp_set_to_msg
    from dexgrasp_hands.grasp_set import GraspSet
    from dexgrasp_hands.hand_model import HandModel
    from dexgrasp_msgs.srv import ValidateGrasps
    from geometry_msgs.msg import Point
    from shape_msgs.msg import MeshTriangle
    from std_msgs.msg import Header
    cylinder = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=24)
    header = Header(frame_id='object')
    model = HandModel('ezgripper')
    n = 4
    grasps = GraspSet('ezgripper', np.repeat(np.eye(3)[None], n, 0), [[0.5, 0.1 * i, 0.0] for i in range(n)],
                      np.zeros((n, model.dof)))
    points = np.asarray(cylinder.sample(512), np.float32)
    request = ValidateGrasps.Request(cloud=xyz_to_cloud(points, header))
    request.mesh.vertices = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in cylinder.vertices]
    request.mesh.triangles = [MeshTriangle(vertex_indices=[int(i) for i in f]) for f in cylinder.faces]
    request.grasps = grasp_set_to_msg(grasps, model.joint_names, header, 'lifecycle')
    response = client.call(ValidateGrasps, f'{NAMESPACE}/validate_grasps', request, timeout_s=120.0)
    assert response.success, response.message


@pytest.fixture
def physics_with_workers(tmp_path):
    log_path = tmp_path / 'physics_node.log'
    node = _start('physics_node', log_path, {'workers': 2, 'cache_dir': str(tmp_path / 'cache')})
    workers = []
    try:
        client = RosClient(DOMAIN_ID, 'lifecycle_test_client')
        try:
            _validate_to_start_workers(client)
        finally:
            client.close()
        workers = _descendants(node.process.pid)
        assert len(workers) >= 2, f'expected the worker processes under physics_node, found {workers}'
        yield node, workers, log_path
    finally:
        node.kill()
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_physics_workers_stop_with_the_node_on_sigint_twice(physics_with_workers):
    node, workers, log_path = physics_with_workers
    _interrupt_twice(node.process)
    _assert_clean_exit(node, [node.process.pid] + workers, log_path)


def test_physics_workers_do_not_outlive_a_killed_node(physics_with_workers):
    node, workers, _ = physics_with_workers
    os.kill(node.process.pid, signal.SIGKILL)         # no close(): only the workers' own watch can end them
    node.process.wait(timeout=30.0)
    elapsed = _wait_gone(workers, KILLED_WORKERS_LIMIT_S, grace_s=0.0)
    alive = [pid for pid in workers if _alive(pid)]
    assert not alive, f'workers {alive} alive {elapsed:.1f} s after SIGKILL'
    print(f'workers gone {elapsed:.2f} s after SIGKILL')
