"""Run independent jobs on a Dask cluster: a local one (``--scheduler dask``) or a running one (an address).

``synthesize_grasps`` (one job per shard) and ``evaluate_sampler`` (one job per hand and object) share it:
``run_on_dask`` hands a job out only when a worker thread is free, asks ``skip(job)`` then, and calls
``finished(result)`` on the client as each job ends. The jobs return their results; whatever is written to
disk is written by the client, so a worker needs no access to the client's filesystem. Dask is imported
here only, and only when a run asks for it.

On a cluster: ``dask scheduler`` on one machine, ``dask worker tcp://<that machine>:8786 --nthreads 1
--nworkers N`` on each machine with the same workspace installed, then ``--scheduler tcp://host:8786``.
"""
from contextlib import contextmanager
import ctypes
from functools import partial
import logging
import os

LOCAL_PROCESSES = 'local-processes'   # --scheduler: this machine's processes, without Dask
LOCAL_DASK = 'dask'                   # --scheduler: a Dask LocalCluster of --workers one-thread processes
CONNECT_TIMEOUT_S = 10.0              # how long to try a scheduler's address before calling it unreachable
WORKER_WAIT_S = 60.0                  # how long a scheduler may be without workers before the run gives up
# glibc mallopt parameters and the values its own dynamic adjustment reaches on 64-bit Linux
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_B, TRIM_THRESHOLD_B = 32 << 20, 64 << 20

_IN_PROCESS_VALIDATOR = None


class SchedulerUnreachable(RuntimeError):
    """The scheduler at the given address did not answer, or has no workers to run the jobs."""


def add_scheduler_argument(parser, default: str, default_help: str) -> None:
    """Add ``--scheduler``: ``default`` (how the command ran before Dask), ``dask``, or an address."""
    parser.add_argument('--scheduler', default=default, metavar='WHERE',
                        help=f"where the jobs run: '{default}' ({default_help}; the default), "
                             f"'{LOCAL_DASK}' (a local Dask cluster of --workers one-thread processes) or "
                             f"a Dask scheduler's address such as tcp://host:8786 (`dask scheduler`; "
                             f"--workers is then the cluster's business)")


def scheduler_address(scheduler: str) -> str | None:
    """Return the address to connect to, or None for a local cluster (``--scheduler dask``)."""
    return None if scheduler == LOCAL_DASK else scheduler


def run_on_dask(jobs: list, run, finished, skip=None, address: str | None = None, workers: int = 1,
                describe=repr) -> None:
    """Run ``run(job)`` for each job on a Dask cluster and ``finished(result)`` on the client as each ends.

    ``address`` None: a LocalCluster of ``workers`` one-thread processes, closed at the end. At most one
    job per worker thread is in flight (counted again as each job ends, so workers joining a cluster are
    used), and ``skip(job)`` is asked when a job is about to be handed out, so that it can judge by the
    jobs finished so far. A job's exception is raised here, with ``describe(job)`` in a note; the jobs
    still running are cancelled. Raises SchedulerUnreachable when ``address`` does not answer.
    """
    if not jobs:
        return
    from distributed import as_completed
    with _connected_client(address, workers) as client:
        pending = iter(jobs)
        in_flight = {}
        completed = as_completed()

        def hand_out_while_free():
            while len(in_flight) < _worker_threads(client):
                job = next((job for job in pending if skip is None or not skip(job)), None)
                if job is None:
                    return
                future = client.submit(_run_on_worker, run, job, pure=False)   # pure=False: run equal jobs
                in_flight[future] = job
                completed.add(future)

        hand_out_while_free()
        for future in completed:
            job = in_flight.pop(future)
            try:
                result = future.result()
            except Exception as error:
                error.add_note(f'raised on a Dask worker by the job {describe(job)}')
                raise
            finished(result)
            hand_out_while_free()


def _run_on_worker(run, job):
    _undo_malloc_trim_threshold()
    return run(job)


def _undo_malloc_trim_threshold() -> None:
    """Let malloc keep freed memory for reuse again in a worker started with Dask's MALLOC_TRIM_THRESHOLD_.

    Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536 (its ``pre-spawn-environ``). A fixed
    threshold stops glibc from raising its mmap threshold, so every array over 128 KiB is mapped and
    page-faulted afresh: 4 million page faults and twice the time for a Barrett shard (32 candidates, 150
    steps). The values set here are those glibc's own adjustment reaches; without glibc nothing changes.
    """
    if 'MALLOC_TRIM_THRESHOLD_' not in os.environ:
        return
    try:
        libc = ctypes.CDLL('libc.so.6')
    except OSError:
        return
    libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_B)
    libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_B)


def _worker_threads(client) -> int:
    return max(1, sum(client.nthreads().values()))


def _connected_client(address: str | None, workers: int):
    return _local_cluster_client(workers) if address is None else _running_cluster_client(address)


@contextmanager
def _local_cluster_client(workers: int):
    import dask
    from distributed import Client, LocalCluster
    # No MALLOC_TRIM_THRESHOLD_ for the workers (_undo_malloc_trim_threshold), nor in this process, which
    # the nanny sets it in before spawning them. Logs: errors only; a worker slow to exit at the end,
    # killed after its result came back, is not news.
    with dask.config.set({'distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_': None}), \
            LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                         dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client


@contextmanager
def _running_cluster_client(address: str):
    from distributed import Client
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, ValueError) as error:
        raise SchedulerUnreachable(f'no Dask scheduler answered at {address} within '
                                   f'{CONNECT_TIMEOUT_S:.0f} s ({error}); start one with `dask scheduler`') \
            from error
    with client:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError as error:
            raise SchedulerUnreachable(f'the Dask scheduler at {address} has had no workers for '
                                       f'{WORKER_WAIT_S:.0f} s; start some with `dask worker {address}`') \
                from error
        yield client


def in_process_validator():
    """Return the physics validator simulating in this process, cached; None without dexgrasp_physics.

    For jobs in a pool or Dask worker: both are daemonic processes, which cannot start the validator's
    own simulation processes.
    """
    global _IN_PROCESS_VALIDATOR
    if _IN_PROCESS_VALIDATOR is None:
        from .validation import find_validator
        validate_grasp_set = find_validator()
        if validate_grasp_set is not None:
            from dexgrasp_physics import PhysicsValidator
            validate_grasp_set = partial(validate_grasp_set, validator=PhysicsValidator(workers=1))
        _IN_PROCESS_VALIDATOR = validate_grasp_set
    return _IN_PROCESS_VALIDATOR
