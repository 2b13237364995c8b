"""synthesize_grasps on Dask: two local workers write the shards one process writes, and a rerun resumes."""
import logging
import socket

import numpy as np
import pytest

from dexgrasp_hands.grasp_set import GraspSet, read_metadata

from dexgrasp_dataset import cli, cluster

# Barrett on the apple at 150 steps keeps a valid grasp (seed 0): the comparison sees grasps, in 2 s a shard.
TINY_SYNTHESIS = ['--hands', 'barrett', '--objects', 'contactdb+apple', '--seeds', '0', '1',
                  '--batch-size', '4', '--steps', '150']
TIMING_KEYS = ('seconds',)      # metadata that differs between runs of the same shard


def _shards(root) -> dict:
    return {path.relative_to(root): path for path in sorted(root.glob('*/*__seed*.npz'))}


def _assert_same_shard(path, other) -> None:
    grasps, other_grasps = GraspSet.load(path), GraspSet.load(other)
    for name in ('rotation', 'translation', 'theta'):
        np.testing.assert_array_equal(getattr(grasps, name), getattr(other_grasps, name))
    assert sorted(grasps.extras) == sorted(other_grasps.extras)
    for key, values in grasps.extras.items():
        np.testing.assert_array_equal(values, other_grasps.extras[key])
    metadata, other_metadata = read_metadata(path), read_metadata(other)
    for key in TIMING_KEYS:
        metadata.pop(key), other_metadata.pop(key)
    assert metadata == other_metadata


def test_two_dask_workers_write_the_shards_one_process_writes_and_a_rerun_skips_them(tmp_path, capsys):
    one_process, on_dask = tmp_path / 'one_process', tmp_path / 'on_dask'
    assert cli.main(TINY_SYNTHESIS + ['--out', str(one_process)]) == 0
    dask_run = TINY_SYNTHESIS + ['--out', str(on_dask), '--scheduler', 'dask', '--workers', '2']
    assert cli.main(dask_run) == 0
    shards = _shards(one_process)
    assert len(shards) == 2 and _shards(on_dask).keys() == shards.keys()
    assert sum(len(GraspSet.load(path)) for path in shards.values()) > 0
    for name, path in shards.items():
        _assert_same_shard(path, on_dask / name)
    written = {name: path.stat().st_mtime_ns for name, path in _shards(on_dask).items()}
    capsys.readouterr()
    assert cli.main(dask_run) == 0
    assert '0 shards to make' in capsys.readouterr().err
    assert {name: path.stat().st_mtime_ns for name, path in _shards(on_dask).items()} == written


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def test_an_unreachable_scheduler_is_named_and_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cluster, 'CONNECT_TIMEOUT_S', 1.0)
    address = f'tcp://127.0.0.1:{_free_port()}'
    assert cli.main(TINY_SYNTHESIS + ['--out', str(tmp_path), '--scheduler', address]) == 2
    assert f'no Dask scheduler answered at {address} within 1 s' in capsys.readouterr().err


@pytest.fixture(scope='module')
def scheduler_address():
    """Return the address of a running two-worker Dask cluster (as `dask scheduler` + workers give)."""
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.ERROR) as running:
        yield running.scheduler_address


def test_the_later_seeds_of_a_pair_that_fills_are_left_out_on_dask_too(scheduler_address):
    jobs = [{'pair': 'a', 'seed': seed} for seed in range(6)] + [{'pair': 'b', 'seed': 0}]
    done = []

    def full(job):                                          # full after two finished shards of its pair
        return sum(finished['pair'] == job['pair'] for finished in done) >= 2

    cluster.run_on_dask(jobs, dict, done.append, full, scheduler_address)   # dict(job): a picklable copy
    seeds_of_a = [job['seed'] for job in done if job['pair'] == 'a']
    assert 2 <= len(seeds_of_a) <= 1 + 2                    # the ones in flight when it filled may finish
    assert [job['seed'] for job in done if job['pair'] == 'b'] == [0]


def test_a_job_that_fails_on_a_worker_raises_here_naming_the_job(scheduler_address):
    with pytest.raises(ValueError, match='invalid literal') as raised:
        cluster.run_on_dask(['1', 'one'], int, lambda result: None, None, scheduler_address)
    assert "raised on a Dask worker by the job 'one'" in raised.value.__notes__
