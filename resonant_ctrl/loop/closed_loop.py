"""
The whole tracking loop in one process, without ROS: the graph's semantics, step by step.

At step k (time ``k ts``) the reference tip ``p_d(t_k)`` gives the joint setpoints by IK, the
motors' measured joint angles give the actual tip by FK, and the controllers answer with the
voltages that the motors hold over ``[t_k, t_k+1)``; the controllers get the setpoint velocity
that the ik node's setpoints carry (the backward difference), for the friction feedforward.
The references, the setpoints and the answers come from the nodes' own cores
(:class:`~resonant_ctrl.loop.reference.ReferenceScheduler`, :class:`~resonant_ctrl.loop.ik.
IkCore`, :class:`~resonant_ctrl.loop.control.ControlCore`), so the node graph computes exactly
this in lockstep mode: this module is both a fast design tool and the oracle of the graph
tests; :func:`resonant_ctrl.study.simulate_config` runs it on a run configuration.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Iterable, NamedTuple, Sequence

import numpy as np
from resonant_ctrl.controller.bank import BankSettings
from resonant_ctrl.kinematics.arm import ArmGeometry, Elbow
from resonant_ctrl.loop.control import ControlCore
from resonant_ctrl.loop.ik import IkCore
from resonant_ctrl.loop.plant import LockstepPlant
from resonant_ctrl.loop.reference import ReferenceScheduler
from resonant_ctrl.sim.motor import JointDrives
from resonant_ctrl.trajectory.switch import Trajectory


class Retune(NamedTuple):
    """A change of the controllers from a step of the loop on (a re-design or a reset)."""

    #: The first step the change acts on.
    step: int
    #: The settings in force from then on.
    settings: BankSettings
    #: The controller's ``~/reset``: every state starts again from zero
    #: (:meth:`ControllerBank.reset`) instead of the bumpless re-design.
    reset: bool = False


@dataclass(frozen=True)
class LoopRun:
    """Sampled signals of a run, one row per step."""

    time: np.ndarray
    reference_tip: np.ndarray
    actual_tip: np.ndarray
    setpoints: np.ndarray
    positions: np.ndarray
    voltages: np.ndarray
    #: The arm's torque on each motor shaft, the mean over the sample before [N m] (zeros for
    #: the linear motors; :attr:`resonant_ctrl.sim.rigid_arm.RigidArmBank.load_torques`).
    load_torques: np.ndarray | None = None

    def tip_error(self) -> np.ndarray:
        """Return the Cartesian tip error norm per step [m]."""
        return np.linalg.norm(self.actual_tip - self.reference_tip, axis=1)

    def max_error_per_loop(self, period: float) -> list[float]:
        """Return the maximum tip error [m] of each complete or partial loop."""
        error = self.tip_error()
        loop = np.floor(self.time / period + 1e-12).astype(int)
        return [float(error[loop == k].max()) for k in range(int(loop.max()) + 1)
                if np.any(loop == k)]


def simulate(trajectory: Trajectory, arm: ArmGeometry, settings: BankSettings,
             motors: JointDrives,
             steps: int, start: Sequence[float] | None = None, elbow: Elbow = 'up',
             baseline: str | None = None, delay: float = 0.0,
             retunes: Sequence[tuple[int, BankSettings] | Retune] = (),
             excitation: Callable[[float], Iterable[float]] | None = None,
             excitation_start: float = 0.0) -> LoopRun:
    """
    Run the loop for ``steps`` steps of ``settings.ts``.

    Parameters
    ----------
    trajectory, arm
        The tip reference (an :class:`~resonant_ctrl.trajectory.Ellipse` or a
        :class:`~resonant_ctrl.trajectory.PathTrajectory`) and the arm.
    settings
        The three controllers.
    motors
        The plant: the three motors, or the rigid arm (reset here to ``start``).
    steps
        Number of steps.
    start
        Initial joint angles; by default the IK of the reference at t = 0.
    elbow
        IK branch.
    baseline
        ``'pd'`` or ``'pid'``: the λ-tuned baseline controllers of the same motors and λ
        (:mod:`resonant_ctrl.controller.baseline`) instead of the resonant ones.
    delay
        Input delay [s], ``0 <= delay < ts``: command k is applied from ``k ts + delay`` on, the
        one before it until then, as in a realtime loop whose answer takes ``delay`` (the
        amplifier applies a command when it arrives). 0 is the sampled loop of the paper.
    retunes
        ``(k, settings)`` or :class:`Retune`: from step ``k`` on the controllers are
        re-designed for ``settings``, bumpless
        (:meth:`~resonant_ctrl.controller.bank.ControllerBank.retuned`), as the controller
        node re-designs between two cycles; with ``reset`` their states start from zero there,
        as after the node's ``~/reset``.
    excitation, excitation_start
        An identification experiment: voltages added to the controllers' outputs, as the
        controller node adds them (:class:`~resonant_ctrl.loop.control.ControlCore`).

    Returns
    -------
    LoopRun
        The signals.

    """
    if retunes and baseline is not None:
        raise ValueError('retunes re-design the resonant controllers, not a baseline')
    ts = settings.ts
    ts_ns = int(round(ts * 1e9))
    plant = LockstepPlant(motors, ts_ns, delay=delay)
    control = ControlCore(baseline=baseline, excitation=excitation,
                          excitation_start=excitation_start)
    control.design(settings)
    schedule = {change[0]: Retune(*change) for change in retunes}
    ik = IkCore(arm, elbow)
    q0 = arm.inverse(trajectory.state(0.0).position, elbow=elbow) if start is None else start
    motors.reset_joints(list(q0))
    out = {name: np.empty((steps, 3)) for name in ('ref', 'act', 'qd', 'q', 'u', 'load')}
    references = ReferenceScheduler(trajectory, 1e9 / ts_ns, 0)  # ticked as /clock, no lookahead
    stamp = plant.start()
    for k in range(steps):
        (_, state), = references.on_clock(stamp).references
        setpoint = ik.setpoint(stamp, state.position)
        q = motors.measured_joint_positions
        measured = (q[0], q[1], q[2])
        if k in schedule:
            change = schedule[k]
            control.design(change.settings)
            if change.reset:  # the design in force, its states zeroed: nothing to re-design
                control.reset()
        u = control.cycle(stamp, setpoint.position, measured, setpoint.velocity)
        out['ref'][k] = state.position
        out['act'][k] = ik.tip(measured)
        out['qd'][k] = setpoint.position
        out['q'][k] = measured
        out['u'][k] = u
        out['load'][k] = motors.load_torques
        stamp = plant.command(stamp, u).stamp_ns
    return LoopRun(np.arange(steps) * ts, out['ref'], out['act'], out['qd'], out['q'],
                   out['u'], out['load'])


def loops_to_steps(loops: float, period: float, ts: float) -> int:
    """Return the number of steps in ``loops`` periods."""
    return int(round(loops * period / ts)) if math.isfinite(period) else 0
