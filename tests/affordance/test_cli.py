"""The segmentation CLI writes a heat map for a cloud file and refuses bad input with exit status 2."""
import numpy as np

from dexgrasp_affordance import cli


def test_cli_writes_a_heat_map(tmp_path, tiny_checkpoint, capsys):
    cloud = tmp_path / 'cloud.npy'
    np.save(cloud, np.random.default_rng(0).normal(size=(500, 3)).astype(np.float32) * 0.05)
    out = tmp_path / 'map.png'
    assert cli.main([str(cloud), 'grasp', '--checkpoint', str(tiny_checkpoint), '--out', str(out)]) == 0
    assert out.is_file() and out.stat().st_size > 10_000
    assert 'nearest trained affordances: grasp 1.00' in capsys.readouterr().out


def test_cli_refuses_an_empty_text(tmp_path, tiny_checkpoint, capsys):
    cloud = tmp_path / 'cloud.npy'
    np.save(cloud, np.zeros((100, 3), np.float32))
    assert cli.main([str(cloud), ' ', '--checkpoint', str(tiny_checkpoint)]) == 2
    assert 'text is empty' in capsys.readouterr().err
