"""physics_node as its own process for the tests that talk to it over DDS."""
from contextlib import contextmanager
import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / 'src' / 'dexgrasp_physics'
NAMESPACE = '/dexgrasp'        # as the launch file puts it
INSTALLED_NODE = ROOT / 'install' / 'dexgrasp_physics' / 'lib' / 'dexgrasp_physics' / 'physics_node'


@contextmanager
def physics_node_process(domain_id: str, cache_dir):
    """Run physics_node (one worker) as its own process on ``domain_id``; this process joins that domain."""
    os.environ['ROS_DOMAIN_ID'] = domain_id
    env = dict(os.environ, PYTHONPATH=f'{SOURCE}:{os.environ.get("PYTHONPATH", "")}')
    # Where `ros2 run` looks; the source module when the package has not been built yet.
    command = [str(INSTALLED_NODE)] if INSTALLED_NODE.exists() else [sys.executable, '-m',
                                                                     'dexgrasp_physics.physics_node']
    command += ['--ros-args', '-r', f'__ns:={NAMESPACE}', '-p', 'workers:=1', '-p', f'cache_dir:={cache_dir}']
    server = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        yield server
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
