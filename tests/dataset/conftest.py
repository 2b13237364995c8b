"""Shared fixtures: a small sphere object field and cached hand models (one thread for torch)."""
import pytest
import torch
import trimesh

from dexgrasp_dataset.object_field import ObjectField

torch.set_num_threads(1)

SPHERE_RADIUS_M = 0.04


@pytest.fixture(scope='session')
def sphere_field():
    """Return a 4 cm sphere as the synthesis sees objects."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=SPHERE_RADIUS_M)
    return ObjectField.from_mesh('sphere', mesh, n_points=1024, n_penetration_points=64, grid=32)


@pytest.fixture(scope='session')
def small_sphere_field():
    """Return a sphere of 2.5 cm radius, inside the Robotiq-3F's flexion aperture: for scissor grasps."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.025)
    return ObjectField.from_mesh('small sphere', mesh, n_points=1024, n_penetration_points=64, grid=32)


@pytest.fixture(scope='session')
def box_field():
    """Return a 6 x 16 x 21 cm box (the cracker box's size): wider than EZGripper's opening on two sides."""
    mesh = trimesh.creation.box(extents=(0.06, 0.16, 0.21))
    return ObjectField.from_mesh('box', mesh, n_points=2048, n_penetration_points=64, grid=32)
