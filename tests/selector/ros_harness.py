"""Start installed DexGrasp executables as processes and talk to them over DDS from the test process."""
import os
import signal
import subprocess
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from dexgrasp_selector.graph import node_executable


class NodeProcess:
    """One installed node (``lib/<package>/<executable>``) running in its own process group."""

    def __init__(self, package: str, executable: str, domain_id: int, parameters: dict | None = None,
                 log_path=None, namespace: str = '/dexgrasp'):
        arguments = [str(node_executable(package, executable)), '--ros-args', '-r', f'__ns:={namespace}']
        arguments += [a for name, value in (parameters or {}).items() for a in ('-p', f'{name}:={value}')]
        self.log = open(log_path, 'w') if log_path else subprocess.DEVNULL
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        self.process = subprocess.Popen(arguments, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                        start_new_session=True)

    def kill(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()

    def stop(self, timeout_s: float = 10.0) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
        if self.log is not subprocess.DEVNULL:
            self.log.close()


class RosClient:
    """A node in the test process with its own context and executor."""

    def __init__(self, domain_id: int, name: str = 'dexgrasp_test_client'):
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def call(self, service_type, name: str, request, timeout_s: float = 60.0):
        client = self.node.create_client(service_type, name)
        assert client.wait_for_service(timeout_sec=60.0), f'{name} never came up'
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout_s), f'{name}: no answer within {timeout_s} s'
        self.node.destroy_client(client)
        return future.result()

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
