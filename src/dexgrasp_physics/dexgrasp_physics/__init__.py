"""Physics Discriminator of DexGrasp in MuJoCo.

``PhysicsValidator`` and ``validate_grasp_set`` are imported on first use: a simulation worker process
imports this package too, and needs MuJoCo, not the validator's torch, Open3D and trimesh.
"""

_LAZY = {'PhysicsValidator': 'validator', 'validate_grasp_set': 'validator'}


def __getattr__(name):
    """Import ``PhysicsValidator`` / ``validate_grasp_set`` from ``.validator`` when first asked for."""
    if name in _LAZY:
        from importlib import import_module
        return getattr(import_module(f'.{_LAZY[name]}', __name__), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
