"""Simulation of many grasps in worker processes, each keeping its compiled (hand, object) models.

Refinement and penetration are batched torch/Open3D work done once in the calling process; only the MuJoCo
part (milliseconds per grasp, single-threaded) is spread over processes, and ``submit`` returns at once so
that the caller measures penetration while the workers simulate. Workers are started with
``spawn``: the node's process has DDS threads, and forking a threaded process is unsafe.
"""
from concurrent import futures
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
import os
import signal
import threading
import time

import numpy as np

from .pieces import ConvexPieces
from .params import PhysicsParams
from .scene import GraspScene
from .simulate import run_acceleration_test

_SCENES = {}          # per process: (hand, mesh hash, model settings) -> GraspScene
MAX_CACHED_SCENES = 32
CHUNKS_PER_WORKER = 4
PARENT_POLL_S = 0.2
STOP_POLL_S = 0.1       # how often a wait for the workers asks whether its caller still wants the answer


def _scene(hand: str, joint_names: tuple, pieces: ConvexPieces, params: PhysicsParams) -> GraspScene:
    key = (hand, pieces.mesh_hash, params.model_key())
    if key not in _SCENES:
        if len(_SCENES) >= MAX_CACHED_SCENES:
            _SCENES.pop(next(iter(_SCENES)))
        _SCENES[key] = GraspScene.build(hand, joint_names, pieces, params)
    return _SCENES[key]


def simulate_chunk(hand: str, joint_names: tuple, pieces: ConvexPieces, params: PhysicsParams,
                   configs: np.ndarray, targets: np.ndarray, record: bool = False) -> list:
    """Run the test for each (config, target) pair; return the SimulationOutcomes in order."""
    scene = _scene(hand, joint_names, pieces, params)
    return [run_acceleration_test(scene, config, target, params, record)
            for config, target in zip(configs, targets)]


def _quiet_worker(parent_pid: int) -> None:
    # One MuJoCo thread per process is the point; keep BLAS/torch from spawning more.
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    # Ctrl-C (or SIGINT to the node's process group) is the node's to handle; the node then closes the pool.
    # The worker was started with SIGINT blocked (see SimulationPool.submit), so none landed in its imports.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # A worker never outlives the process that started it, even one killed with SIGKILL (no close() then).
    # The parent's pid comes from the parent: a worker still importing when the parent died would read the
    # pid of its new parent (init) here, and watch that one for ever.
    if os.getppid() != parent_pid:
        os._exit(0)
    threading.Thread(target=_exit_with_parent, args=(parent_pid,), name='watch-parent', daemon=True).start()


def _started() -> int:
    """Do nothing in a worker (SimulationPool.start): the call only makes the pool start its processes."""
    return os.getpid()


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(0)


class PendingOutcomes:
    """Outcomes being simulated: futures of the workers' chunks, or the finished list of an in-process run."""

    def __init__(self, chunks: list):
        """Keep the chunks in input order (futures or lists)."""
        self._chunks = chunks

    def result(self, stop=None) -> list | None:
        """Wait for every chunk; return the SimulationOutcomes in input order.

        ``stop()`` (a reason or None) is asked every STOP_POLL_S while waiting; on a reason the chunks not yet
        started are cancelled and None is returned (a running chunk ends in its worker, unread).
        """
        for chunk in self._chunks:
            while not isinstance(chunk, list) and stop is not None and not _finished(chunk, STOP_POLL_S):
                if stop():
                    self.cancel()
                    return None
        return [outcome for chunk in self._chunks
                for outcome in (chunk if isinstance(chunk, list) else chunk.result())]

    def cancel(self) -> None:
        """Drop the chunks no worker has started (a running one ends in its worker, unread)."""
        for chunk in self._chunks:
            if not isinstance(chunk, list):
                chunk.cancel()


def _finished(future, timeout_s: float) -> bool:
    return not futures.wait([future], timeout=timeout_s).not_done


class SimulationPool:
    """``workers`` processes (1: run in this process), used for every call until closed."""

    def __init__(self, workers: int | None = None):
        """Start nothing yet: the processes start on the first call that needs more than one."""
        self.workers = max(1, int(workers or os.cpu_count() or 1))
        self._executor = None
        self._starting = []       # the start-up calls of start(), awaited (briefly) by close()

    def run(self, hand, joint_names, pieces, params, configs, targets, record=False) -> list:
        """Simulate all grasps; outcomes in input order (``submit(...).result()``)."""
        return self.submit(hand, joint_names, pieces, params, configs, targets, record).result()

    def submit(self, hand, joint_names, pieces, params, configs, targets, record=False) -> 'PendingOutcomes':
        """Start simulating all grasps and return at once, so the caller can work meanwhile."""
        n = len(configs)
        if self.workers == 1 or n < 2:
            chunk = simulate_chunk(hand, tuple(joint_names), pieces, params, configs, targets, record)
            return PendingOutcomes([chunk])
        # A holding grasp costs the full 6 x 60 control steps, a dropped one a fraction of it: several small
        # chunks per worker keep both busy to the end (a chunk costs ~1 ms to send; scenes stay cached).
        bounds = np.linspace(0, n, min(n, self.workers * CHUNKS_PER_WORKER) + 1).astype(int)
        return PendingOutcomes(self._submit([(simulate_chunk, hand, tuple(joint_names), pieces, params,
                                              configs[a:b], targets[a:b], record)
                                             for a, b in zip(bounds[:-1], bounds[1:]) if b > a]))

    def start(self) -> None:
        """Start the worker processes now and return at once, so that the first request does not wait.

        Each imports MuJoCo (about half a second; seconds on a busy machine) while the node starts serving.
        """
        if self.workers > 1 and self._executor is None:
            self._starting = self._submit([(_started,)] * self.workers)

    def _submit(self, calls: list) -> list:
        """Submit ``(function, *arguments)`` calls to the workers (started on first use); return futures."""
        if self._executor is None:
            context = multiprocessing.get_context('spawn')
            self._executor = ProcessPoolExecutor(self.workers, mp_context=context, initializer=_quiet_worker,
                                                 initargs=(os.getpid(),))
        # submit() starts the worker processes (on demand): they inherit this thread's blocked SIGINT, so a
        # Ctrl-C while a worker is still importing cannot end it with a KeyboardInterrupt traceback.
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return [self._executor.submit(*call) for call in calls]
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def close(self, grace_s: float = 0.5) -> None:
        """Stop the workers: pending chunks are cancelled, a worker still alive after ``grace_s`` ends.

        An idle worker's own exit (interpreter finalization with torch and MuJoCo loaded) takes seconds on a
        busy machine; its state is only a cache, so it is not waited for beyond ``grace_s``.
        """
        if self._executor is None:
            return
        deadline = time.monotonic() + grace_s
        # A worker that reports its start while the pool's pipes close prints a BrokenPipeError traceback into
        # the node's log (Ctrl-C right after "serving"): let those reports land first, within the grace.
        futures.wait(self._starting, timeout=grace_s)
        self._starting = []
        processes = list((getattr(self._executor, '_processes', None) or {}).values())
        self._executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(1.0)
        self._executor = None
