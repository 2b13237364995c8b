"""Shared fixtures: the package from the source tree, a cylinder built here, a single-process validator."""
from pathlib import Path
import sys

import pytest
import trimesh

SOURCE = Path(__file__).resolve().parents[2] / 'src' / 'dexgrasp_physics'
sys.path.insert(0, str(SOURCE))   # test the checkout, whether or not it has been rebuilt

from dexgrasp_physics.params import PhysicsParams  # noqa: E402
from dexgrasp_physics.validator import PhysicsValidator  # noqa: E402

CYLINDER_RADIUS_M = 0.03
CYLINDER_HEIGHT_M = 0.12


@pytest.fixture(scope='session')
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp('dexgrasp_cache')


@pytest.fixture(scope='session')
def cylinder():
    return trimesh.creation.cylinder(radius=CYLINDER_RADIUS_M, height=CYLINDER_HEIGHT_M, sections=48)


@pytest.fixture(scope='session')
def validator(cache_dir):
    judge = PhysicsValidator(PhysicsParams(), workers=1, cache_dir=cache_dir)
    yield judge
    judge.close()


@pytest.fixture(scope='session')
def cylinder_target(validator, cylinder):
    return validator.prepare_object(mesh=cylinder)
