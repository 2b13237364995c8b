"""The paper's test of one grasp in a compiled scene: settle, then six accelerations from the same start.

The hand starts at the grasp as given and its position controller aims at the refined grasp, so during
settling the fingers close onto the object, which is held by heavy damping meanwhile (otherwise the push
that resolves a millimetre of initial penetration sends a weightless object drifting away). The settled
state is stored, and for each of +x, -x, +y, -y, +z, -z the simulation restarts from it with a uniform
acceleration of the object (a force ``m a`` at its centre of mass) for 1 s = 60 control steps. The
displacement of a direction is the distance of the object's centre of mass at the end from where the grasp
put it, so an object shoved away while closing counts too.
"""
from dataclasses import dataclass

import mujoco
import numpy as np

from .params import DIRECTION_VECTORS, PhysicsParams, TEST_DIRECTIONS
from .scene import GraspScene

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_CHECK_EVERY_STEPS = 6          # control steps (0.1 s) between checks for an object in free flight


@dataclass
class SimulationOutcome:
    """The result of the six-direction test of one grasp."""

    displacement_m: np.ndarray          # (6,) in TEST_DIRECTIONS order
    valid: bool
    failure_reason: str
    settle_displacement_m: float
    settled_config: np.ndarray          # (6 + dof,) hand configuration after settling
    trajectory_m: np.ndarray | None     # (6, test_steps + 1, 3) object positions, when asked for


def _unstable(scene: GraspScene) -> bool:
    warnings = scene.data.warning
    bad_acceleration = warnings[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
    return bool(bad_acceleration or not np.isfinite(scene.data.qpos).all())


def _failure_reason(displacement: np.ndarray, threshold: float) -> str:
    worst = int(np.argmax(displacement))
    if displacement[worst] <= threshold:
        return ''
    failed = [TEST_DIRECTIONS[i] for i in np.flatnonzero(displacement > threshold)]
    return (f'object moved {displacement[worst] * 100:.1f} cm under {TEST_DIRECTIONS[worst]} '
            f'(limit {threshold * 100:g} cm; failed {",".join(failed)})')


def _free_flight_end(scene: GraspScene, acceleration: np.ndarray, remaining_s: float) -> np.ndarray:
    """Where the centre of mass of an object that touches nothing ends up: x + v t + a t^2 / 2."""
    position, velocity = scene.object_position(), scene.object_velocity()
    return position + velocity * remaining_s + 0.5 * acceleration * remaining_s ** 2


def _run_direction(scene: GraspScene, start_state: np.ndarray, acceleration: np.ndarray,
                   params: PhysicsParams, origin: np.ndarray, record: bool) -> tuple:
    """Run one direction's test; return the object's final centre of mass and, if asked, its path."""
    model, data = scene.model, scene.data
    mujoco.mj_setState(model, data, start_state, _STATE)
    data.xfrc_applied[scene.object_body, :3] = scene.object_mass_kg * acceleration
    if not record:
        # An object already past the threshold that touches nothing flies on under the uniform force alone:
        # its end point is closed-form, and the verdict cannot change (a contact could only slow it).
        for done in range(0, params.test_steps, _CHECK_EVERY_STEPS):
            chunk = min(_CHECK_EVERY_STEPS, params.test_steps - done)
            mujoco.mj_step(model, data, nstep=chunk * params.solver.substeps)
            away = np.linalg.norm(scene.object_position() - origin) > params.threshold_m
            if away and not scene.object_in_contact():
                remaining = (params.test_steps - done - chunk) / params.control_rate_hz
                return _free_flight_end(scene, acceleration, remaining), None
        return scene.object_position(), None
    mujoco.mj_kinematics(model, data)     # positions of the restored state (touches no dynamics)
    path = [scene.object_position()]
    for _ in range(params.test_steps):
        mujoco.mj_step(model, data, nstep=params.solver.substeps)
        path.append(scene.object_position())
    return path[-1], np.array(path)


def run_acceleration_test(scene: GraspScene, config: np.ndarray, target_config: np.ndarray,
                          params: PhysicsParams, record_trajectory: bool = False) -> SimulationOutcome:
    """Settle ``config`` toward ``target_config`` and run the six-direction test."""
    model, data = scene.model, scene.data
    scene.reset(config, target_config)
    origin = scene.object_position()
    if params.settle_steps:
        mujoco.mj_step(model, data, nstep=params.settle_steps * params.solver.substeps)
    scene.hold_object(False)
    settled_config = scene.hand_config()
    settle_displacement = float(np.linalg.norm(scene.object_position() - origin))
    start_state = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, start_state, _STATE)
    displacement = np.zeros(len(TEST_DIRECTIONS))
    trajectories = []
    unstable = _unstable(scene)
    for i, direction in enumerate(DIRECTION_VECTORS):
        acceleration = params.acceleration_m_s2 * np.asarray(direction, dtype=float)
        end, path = _run_direction(scene, start_state, acceleration, params, origin, record_trajectory)
        unstable = unstable or _unstable(scene)
        displacement[i] = np.linalg.norm(end - origin)
        trajectories.append(path)
    data.xfrc_applied[:] = 0.0
    if unstable:
        displacement[:] = np.where(np.isfinite(displacement), displacement, np.inf)
        reason = 'simulation became unstable (MuJoCo bad acceleration); the grasp is probably sunk deep'
        return SimulationOutcome(displacement, False, reason, settle_displacement, settled_config, None)
    reason = _failure_reason(displacement, params.threshold_m)
    trajectory = np.stack(trajectories) if record_trajectory else None
    return SimulationOutcome(displacement, not reason, reason, settle_displacement, settled_config,
                             trajectory)
