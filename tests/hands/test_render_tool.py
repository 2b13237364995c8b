"""The render_hands tool writes the five-hand picture and refuses bad arguments with a reason."""
from dexgrasp_hands.cli import main


def test_five_hand_png(tmp_path):
    out = tmp_path / 'hands.png'
    assert main(['--out', str(out), '--points', '256']) == 0
    assert out.stat().st_size > 20000 and out.read_bytes()[:4] == b'\x89PNG'


def test_hand_beside_object(tmp_path):
    out = tmp_path / 'allegro_mug.png'
    args = ['--hands', 'allegro', '--object', 'contactdb+mug', '--points', '256', '--out', str(out)]
    assert main(args) == 0


def test_bad_arguments_exit_2(capsys):
    assert main(['--hands', 'robotiq_2f']) == 2
    assert 'unknown hand' in capsys.readouterr().err
    assert main(['--hands', 'barrett', '--theta', '0,1']) == 2
    assert 'barrett has 8 joints' in capsys.readouterr().err
