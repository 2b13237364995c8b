"""Physics validation of synthesized candidates (``dexgrasp_physics.validate_grasp_set``).

``validate(grasps, object_name)`` returns the grasps with the physics results in ``extras``: ``valid``
(bool), ``displacement_m`` (N, 6) and ``physics_penetration_m`` (N,), and ``physics_validated`` (all True).
When no validator can be had the grasps come back with ``physics_validated`` all False and no ``valid``
flag: unvalidated candidates are never marked valid.
"""
from dataclasses import asdict
import hashlib
import json

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet


# The fields a judgement adds to a GraspSet (stripped before judging again).
PHYSICS_KEYS = ('valid', 'displacement_m', 'physics_penetration_m', 'physics_validated')


def find_validator():
    """Return the physics validator function, or None when ``dexgrasp_physics`` is not installed."""
    try:
        from dexgrasp_physics import validate_grasp_set
    except ImportError:
        return None
    return validate_grasp_set


def validator_settings() -> dict | None:
    """Return what identifies the current validator's verdicts: its protocol tag and a hash of all settings.

    Stored in every shard's metadata, so ``revalidate`` can tell which shards were judged under other
    settings. None when ``dexgrasp_physics`` is not installed.
    """
    try:
        from dexgrasp_physics.params import PhysicsParams
    except ImportError:
        return None
    params = PhysicsParams()
    digest = hashlib.sha256(json.dumps(asdict(params), sort_keys=True).encode()).hexdigest()[:12]
    return {'protocol': params.protocol_tag, 'settings_hash': digest}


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
