"""How every DexGrasp node starts and stops: start-up parameter refusals and a clean shutdown.

``run_node(make_node)`` is each node's ``main()``:

- A parameter value given at start-up (``-p hand:=foo_hand``, a launch argument, a YAML file) goes through
  the same check as a later ``ros2 param set``; a refused value ends the process with **one line** on stderr
  naming the parameter and what it accepts, and exit code 2 (no traceback). The node never starts with a
  value it would refuse later.
- SIGINT and SIGTERM, however many and however close together (a terminal's Ctrl-C reaches the whole process
  group and ``ros2 launch`` forwards one more), stop the node the same way: the executor stops, the node's
  ``close`` hook runs (e.g. the physics worker pool), the node is destroyed and rclpy shut down, and the
  process exits with code 0 within about a second, without a traceback. rclpy's own signal handlers are not
  installed, so no ``KeyboardInterrupt`` can land in the middle of the teardown.
- A node that dies without saying goodbye (SIGKILL, a crash) leaves every other process's ROS graph within
  about 1 s, not Fast DDS's default 20 s: the node's DDS participant announces a 1 s lease
  (``config/fastdds_peer_lease.xml``, see ``use_peer_lease``), so a plan waiting on it fails within 2 s.
"""
import os
from pathlib import Path
import signal
import sys
import threading
import time
import traceback

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

STARTUP_REFUSED_EXIT_CODE = 2
PEER_LEASE_PROFILE = 'config/fastdds_peer_lease.xml'     # in share/dexgrasp_hands (or the source tree)
PEER_LEASE_SWITCH = 'DEXGRASP_PEER_LEASE'               # 'dds': keep Fast DDS's own 20 s lease
# Fast DDS reads its XML profiles from the file these name (2.x the first, 3.x the second).
DDS_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
# The naming rule every node shares: one object cloud topic (each node's cloud_topic parameter defaults to
# it, relative so a namespace moves it), one status topic per node, results latched for a late RViz.
CLOUD_TOPIC = 'object_cloud'
STATUS_TOPIC = '~/status'
RESULT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
# A caller that gives up on a long call says so on a topic beside the service (as an action's cancel_goal):
# std_msgs/String with the request's call_id, reliable and deep enough for a burst of abandoned calls.
CANCEL_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# The most resident memory (VmHWM, MiB) a node, with its worker processes, reaches for any request its
# input checks accept (the largest cloud is downsampled, grasps and candidates are capped):
# `benchmark_reliability --worst-case` sends those requests and compares (docs/reliability.md).
MEMORY_CAP_MIB = {'sampler_node': 1024, 'physics_node': 1536, 'affordance_node': 1024, 'selector_node': 1024}


def cancel_topic(service_name: str) -> str:
    """Return the topic on which callers cancel calls of ``service_name`` (resolved): ``<service>/cancel``."""
    return f'{service_name.rstrip("/")}/cancel'


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
BEFORE_STOP_LIMIT_S = 2.5       # a node's before_stop hook gets this long; the teardown after it about 1.5 s


class StartupParameterError(ValueError):
    """A parameter value the node was started with and refuses."""

    def __init__(self, name: str, reason: str):
        """Keep the parameter's name with the reason (which says what is accepted)."""
        super().__init__(f'parameter {name!r}: {reason}')
        self.name = name


def check_startup_parameters(node, check, names=None) -> None:
    """Run the node's set-parameters ``check`` on each start-up value; raise StartupParameterError.

    ``check(parameters) -> SetParametersResult`` is the callback the node registers with
    ``add_on_set_parameters_callback``; each parameter is checked on its own so the refusal names it.
    """
    for name in names if names is not None else sorted(node._parameters):
        result = check([node.get_parameter(name)])
        if not result.successful:
            raise StartupParameterError(name, result.reason)


def _declaration_refusal(error) -> str | None:
    """One line for rclpy's refusal of a declared value (range or type), or None for other errors.

    rclpy words them '<what>: <parameter name>', the range one 'Invalid parameter value (<value>) for
    parameter. Reason: <descriptor's reason>: <name>'.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    if not isinstance(error, (InvalidParameterTypeException, InvalidParameterValueException)):
        return None
    text, _, name = ' '.join(str(error).split()).rpartition(': ')
    if 'Reason: ' in text:
        text = text.split('Reason: ', 1)[1]
    return str(StartupParameterError(name, text))


def use_peer_lease(environ=os.environ) -> str | None:
    """Make this process's DDS participant announce the short lease; return the profile used, or None.

    The lease is the time after which the *other* processes drop this one when they hear nothing from it, so
    every node sets it for itself (clients need nothing). It must be set before ``rclpy.init``. A profile of
    the user's (either Fast DDS variable set) wins, and ``DEXGRASP_PEER_LEASE=dds`` keeps Fast DDS's default.
    """
    from .assets import package_file
    if environ.get(PEER_LEASE_SWITCH, '').lower() == 'dds':
        return None
    if any(environ.get(name) for name in DDS_PROFILE_VARIABLES):
        return None
    if 'fastrtps' not in environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp'):   # Fast DDS is the default
        return None
    profile = package_file('dexgrasp_hands', PEER_LEASE_PROFILE, Path(__file__).resolve().parents[1])
    if not profile.is_file():
        return None
    for name in DDS_PROFILE_VARIABLES:
        environ[name] = str(profile)
    return str(profile)


class _Stopper:
    """Signal handler: the first signal asks the node to stop; later ones change nothing."""

    def __init__(self):
        self.requested = threading.Event()
        self.spinning = False
        self._raised = False

    def __call__(self, number, _frame) -> None:
        self.requested.set()
        if not self.spinning and not self._raised:
            # Still starting (loading a checkpoint can take seconds): abandon the start at once.
            self._raised = True
            raise KeyboardInterrupt


def run_node(make_node, num_threads: int | None = None, close=None, args=None,
             exit_process: bool = True, before_stop=None) -> int:
    """Build the node with ``make_node()``, spin it on a MultiThreadedExecutor until a signal, stop cleanly.

    ``before_stop(node)`` runs first, while the executor still spins (a node answers the requests it holds);
    ``close(node)`` runs after the executor stopped and before the node is destroyed. Returns the exit code
    (0 after a signal, 2 after a refused start-up parameter). With ``exit_process`` (a node's ``main``), the
    process ends right after the teardown with that code: interpreter finalization (seconds with torch,
    MuJoCo and Open3D loaded, and deaf to signals handled in Python) is skipped, since everything that
    needed an orderly end (executor, node, rclpy, worker processes) has had it.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    stopper = _Stopper()
    for number in _STOP_SIGNALS:
        signal.signal(number, stopper)
    program = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else 'node'
    node, executor, code = None, None, 1
    use_peer_lease()
    try:
        rclpy.init(args=args if args is not None else sys.argv,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = make_node()
        except StartupParameterError as error:
            print(f'{program}: {error}', file=sys.stderr, flush=True)
            code = STARTUP_REFUSED_EXIT_CODE
        except Exception as error:
            text = _declaration_refusal(error)
            if text is None:
                raise
            print(f'{program}: {text}', file=sys.stderr, flush=True)
            code = STARTUP_REFUSED_EXIT_CODE
        else:
            code = 0
            executor = MultiThreadedExecutor(num_threads=num_threads)
            executor.add_node(node)
            stopper.spinning = True
            while not stopper.requested.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception:  # a bug: say where, then still tear down
        traceback.print_exc()
        code = 1
    finally:
        stopper.spinning = True          # from here on a signal only sets the flag
        if node is not None and executor is not None and before_stop is not None:
            _stop_while_spinning(node, executor, before_stop)
        _teardown(node, executor, close)
        if exit_process:
            for number in _STOP_SIGNALS:
                signal.signal(number, signal.SIG_IGN)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    return code


def _stop_while_spinning(node, executor, before_stop, limit_s: float = BEFORE_STOP_LIMIT_S) -> None:
    """Run ``before_stop(node)`` in a thread while this one spins: answers go out through the executor.

    (rclpy sends an action's result from a task on the executor, so a stopped executor would never send it.)
    """
    finished = threading.Event()

    def run():
        try:
            _run_hook('before_stop', before_stop, node)
        finally:
            finished.set()
    threading.Thread(target=run, name='before-stop', daemon=True).start()
    deadline = time.monotonic() + limit_s
    while not finished.is_set() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


def _teardown(node, executor, close) -> None:
    import rclpy
    deadline = time.monotonic() + 1.5
    if executor is not None:
        executor.shutdown(timeout_sec=0.5)
        pool = getattr(executor, '_executor', None)     # MultiThreadedExecutor's thread pool: idle threads go
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
    if node is not None and close is not None:
        _run_hook('close', close, node)
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
    # A callback still running (a plan waiting on a peer, a simulation) gets until the deadline.
    for thread in threading.enumerate():
        if thread is not threading.current_thread() and not thread.daemon:
            thread.join(timeout=max(0.0, deadline - time.monotonic()))


def _run_hook(name: str, hook, node) -> None:
    try:
        hook(node)
    except Exception as error:  # the process is ending: say what failed, do not hang on it
        print(f'shutdown ({name}): {type(error).__name__}: {error}', file=sys.stderr, flush=True)
