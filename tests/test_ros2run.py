"""scripts/ros2run finds installed executables where `ros2 run` looks, and names what it cannot find."""
from pathlib import Path
import subprocess

ROOT = Path(__file__).resolve().parents[1]


def test_ros2run_starts_an_installed_executable(tmp_path):
    out = tmp_path / 'barrett.png'
    result = subprocess.run([str(ROOT / 'scripts' / 'ros2run'), 'dexgrasp_hands', 'render_hands', '--hands',
                             'barrett', '--points', '128', '--out', str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert out.exists()


def test_ros2run_names_a_missing_executable():
    result = subprocess.run([str(ROOT / 'scripts' / 'ros2run'), 'dexgrasp_hands', 'no_such_tool'],
                            capture_output=True, text=True)
    assert result.returncode == 1
    assert "no executable 'no_such_tool' in package 'dexgrasp_hands'" in result.stderr
