"""Lint as ament_python packages do it: flake8 (pycodestyle + pyflakes) and pep257 docstrings."""
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def test_flake8_and_pep257_clean():
    targets = [str(p) for p in sorted((ROOT / 'src').glob('*/')) if (p / 'setup.py').exists()]
    targets += [str(ROOT / 'tests'), str(ROOT / 'scripts')]
    result = subprocess.run([sys.executable, '-m', 'flake8', *targets], cwd=ROOT, capture_output=True,
                            text=True)
    assert result.returncode == 0, f'flake8 found problems:\n{result.stdout}{result.stderr}'
