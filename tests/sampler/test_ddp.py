"""Distributed data-parallel training through torchrun: two processes on the CPU (gloo)."""
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np

from conftest import synthetic_grasp_sets


def _write_dataset(root: Path) -> None:
    from dexgrasp_dataset.dataset import rebuild_index, write_shard
    for grasps in synthetic_grasp_sets()[:1]:
        n = len(grasps)
        grasps.extras = {'candidate_ok': np.ones(n, bool), 'energy': np.zeros(n),
                         'penetration_m': np.zeros(n), 'contact_distance_m': np.zeros(n)}
        write_shard(root, grasps, {'hand': grasps.hand, 'object': grasps.object_name, 'split': 'train',
                                   'seed': 0, 'validated': False, 'n_valid': None})
    rebuild_index(root)


def test_torchrun_two_cpu_processes(tmp_path):
    _write_dataset(tmp_path / 'data')
    torchrun = shutil.which('torchrun') or str(Path(sys.executable).with_name('torchrun'))
    out = tmp_path / 'out'
    command = [torchrun, '--standalone', '--nproc_per_node', '2', '-m', 'dexgrasp_sampler.workspace',
               '--data-root', str(tmp_path / 'data'), '--include-unvalidated',
               '--objects', 'contactdb+cube_medium', '--iterations', '4', '--batch-size', '8',
               '--width', '32', '--layers', '1', '--checkpoint-every', '2',
               '--out', str(out)]
    env = dict(os.environ, OMP_NUM_THREADS='1')
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    rows = (out / 'train_log.csv').read_text().strip().splitlines()
    assert rows[-1].split(',')[-1] == '2'                          # world_size
    import torch
    state = torch.load(out / 'final_ema.pt', weights_only=False)
    assert state['world_size'] == 2 and state['data']['include_unvalidated'] is True
    assert json.dumps(state['config'])
