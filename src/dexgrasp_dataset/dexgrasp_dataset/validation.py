"""The seam to the physics validator (package ``dexgrasp_physics``, written in parallel).

``validate(grasps, object_name)`` returns the grasps with the physics results in ``extras``: ``valid``
(bool), ``displacement_m`` (N, 6) and ``physics_penetration_m`` (N,), and ``physics_validated`` (all True).
When the validator is not importable the grasps come back with ``physics_validated`` all False and no
``valid`` flag: unvalidated candidates are never marked valid.
"""
import importlib

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet

# Where the validator's library function is expected (first found wins); it takes (GraspSet, object name)
# and returns a GraspSet with extras valid, displacement_m and penetration_m.
_VALIDATOR_LOCATIONS = (('dexgrasp_physics', 'validate_grasp_set'),
                        ('dexgrasp_physics.validate', 'validate_grasp_set'))


def find_validator():
    """Return the physics validator function, or None when ``dexgrasp_physics`` does not offer one yet."""
    for module_name, function_name in _VALIDATOR_LOCATIONS:
        try:
            module = importlib.import_module(module_name)
        except ImportError:
            continue
        function = getattr(module, function_name, None)
        if callable(function):
            return function
    return None


def validate(grasps: GraspSet, object_name: str, validator=None) -> GraspSet:
    """Run the physics validator on ``grasps``; without one, flag them unvalidated (never valid)."""
    validator = validator or find_validator()
    extras = dict(grasps.extras)
    if validator is None or len(grasps) == 0:
        extras['physics_validated'] = np.zeros(len(grasps), dtype=bool)
        return GraspSet(grasps.hand, grasps.rotation, grasps.translation, grasps.theta, grasps.object_name,
                        grasps.frame_id, extras)
    checked = validator(grasps, object_name)
    for key in ('valid', 'displacement_m'):
        if key not in checked.extras:
            raise ValueError(f'physics validator returned no {key!r}; got {sorted(checked.extras)}')
    extras['valid'] = np.asarray(checked.extras['valid'], dtype=bool)
    extras['displacement_m'] = np.asarray(checked.extras['displacement_m'], dtype=np.float32)
    if 'penetration_m' in checked.extras:
        extras['physics_penetration_m'] = np.asarray(checked.extras['penetration_m'], dtype=np.float32)
    extras['physics_validated'] = np.ones(len(grasps), dtype=bool)
    return GraspSet(grasps.hand, grasps.rotation, grasps.translation, grasps.theta, grasps.object_name,
                    grasps.frame_id, extras)
