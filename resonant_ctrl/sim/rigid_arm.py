"""
The arm as a rigid body in MuJoCo: coupled link dynamics, gravity and friction behind the motors.

The MuJoCo model (:func:`rigid_arm_mjcf`, an MJCF document generated from the
:class:`~resonant_ctrl.kinematics.ArmGeometry`) has the kinematic chain of
:mod:`resonant_ctrl.kinematics.urdf` (joint1 about ``z``, joint2 and joint3 about ``-y``, ``q = 0``
stretched along ``+x``; its ``tip`` site is :meth:`ArmGeometry.forward`), the link masses and
inertias of :func:`~resonant_ctrl.sim.rigid_body.link_inertias`, gravity along ``-z``, and
viscous and Coulomb friction at the joints.

Each motor is the paper's ``K / (s (T s + 1))`` made physical with its rotor inertia ``J_m``:
``J_m theta'' = (K J_m / T) u - (J_m / T) theta' - tau_l``, with ``tau_l`` the torque the arm
puts on the shaft through the gear (``theta = N q``). In joint terms that is, for each joint,
MuJoCo's

    armature  N^2 J_m,    damping  N^2 J_m / T (+ the joint's viscous friction),
    actuator  gear N K J_m / T  (joint torque per volt).

With massless links, no gravity and no friction each joint is therefore exactly
``K / (s (T s + 1))`` from voltage to motor angle; the links add ``tau_l``.

The voltage is held over each sample ``ts`` (zero-order hold, as the linear backend); MuJoCo
integrates it in ``ts / substep`` steps of its classical Runge-Kutta integrator (``RK4``,
fourth order): the motor pole ``-1/T`` gives ``h / T = 0.044`` at 0.25 ms, where RK4's error
per step is ``(h/T)^5 / 120 = 1.4e-9`` of the transient, while MuJoCo's Euler and implicit
integrators are first order (an error of ``h / (2 T) = 2 %`` of each transient). The derivation
of the resulting tolerance against the exact linear model is in
``test/unit/sim/test_rigid_arm.py``.

:class:`RigidArmBank` steps the model with the interface of
:class:`~resonant_ctrl.sim.motor.MotorBank` (:class:`~resonant_ctrl.sim.motor.JointDrives`),
the same encoder and noise model on the motor angle, and reports the load torque per motor.
No rclpy here.
"""

from __future__ import annotations

import math
from typing import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.kinematics.urdf import JOINT_AXES, JOINT_NAMES, LINK_NAMES, TIP_FRAME
from resonant_ctrl.sim.motor import MotorModel
from resonant_ctrl.sim.rigid_body import link_inertias, RigidArmParameters

#: MuJoCo refuses moving bodies lighter than ``mjMINVAL = 1e-15``: a massless link is written
#: with this mass [kg] and these moments [kg m^2], 1e-11 of the smallest armature (0.26 kg m^2
#: at joint 3 with the paper's motors) at most: far below the integrator's error.
MASS_FLOOR = 1e-12
INERTIA_FLOOR = 1e-12
#: The integrator, and why: see the module docstring.
INTEGRATOR = 'RK4'


def _num(value: float) -> str:
    """Write a float so that MuJoCo reads back the same double."""
    return repr(float(value))


def _vector(values: Sequence[float]) -> str:
    return ' '.join(_num(value) for value in values)


def rigid_arm_mjcf(arm: ArmGeometry, motors: Sequence[MotorModel],
                   body: RigidArmParameters | None = None) -> str:
    """
    Generate the MuJoCo model (MJCF) of the arm and its three drives.

    Parameters
    ----------
    arm
        Link lengths (the joint limits are the IK's, not modelled as stops).
    motors
        The three drives (their ``plant``'s K, T and N are used).
    body
        Masses, friction, gravity, rotor inertia and integration step; the defaults if omitted.

    Returns
    -------
    str
        The MJCF document.

    Raises
    ------
    ValueError
        If there are not three motors.

    """
    body = body or RigidArmParameters()
    if len(motors) != 3:
        raise ValueError(f'motors must be three MotorModel (joint1..joint3), got {len(motors)}')
    inertias = link_inertias(arm, body)
    offsets = ((0.0, 0.0, 0.0), (0.0, 0.0, arm.base_height), (arm.upper_arm, 0.0, 0.0))
    lines = [
        '<mujoco model="resonant_arm">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_num(body.substep)}" integrator="{INTEGRATOR}" '
        f'gravity="0 0 {_num(-body.gravity)}">',
        '    <flag contact="disable"/>',
        '  </option>',
        '  <worldbody>',
    ]
    indent = '    '
    for index, (link, joint, inertia, offset, axis) in enumerate(
            zip(LINK_NAMES, JOINT_NAMES, inertias, offsets, JOINT_AXES)):
        plant = motors[index].plant
        rotor = body.rotor_inertia[index]
        ratio2 = plant.gear_ratio * plant.gear_ratio
        damping = ratio2 * rotor / plant.T + body.viscous_friction[index]
        mass = inertia.mass if inertia.mass > 0.0 else MASS_FLOOR
        moments = [max(moment, INERTIA_FLOOR) for moment in inertia.inertia]
        lines += [
            f'{indent}<body name="{link}" pos="{_vector(offset)}">',
            f'{indent}  <joint name="{joint}" type="hinge" axis="{_vector(axis)}" '
            f'armature="{_num(ratio2 * rotor)}" damping="{_num(damping)}" '
            f'frictionloss="{_num(body.coulomb_friction[index])}"/>',
            f'{indent}  <inertial pos="{_vector(inertia.com)}" mass="{_num(mass)}" '
            f'diaginertia="{_vector(moments)}"/>',
        ]
        indent += '  '
    lines.append(f'{indent}<site name="{TIP_FRAME}" pos="{_num(arm.forearm)} 0 0"/>')
    for _ in range(3):
        indent = indent[:-2]
        lines.append(f'{indent}</body>')
    lines += ['  </worldbody>', '  <actuator>']
    for index, joint in enumerate(JOINT_NAMES):
        plant = motors[index].plant
        torque_per_volt = plant.gear_ratio * plant.K * body.rotor_inertia[index] / plant.T
        lines.append(f'    <motor name="motor{index + 1}" joint="{joint}" '
                     f'gear="{_num(torque_per_volt)}"/>')
    lines += ['  </actuator>', '</mujoco>', '']
    return '\n'.join(lines)


class RigidArmBank:
    """
    The three drives and the rigid arm in MuJoCo, stepped like the linear ``MotorBank``.

    The state is MuJoCo's joint angles and velocities; the motor angle is ``N q``, measured
    with each motor's encoder resolution and noise (drawn once per sample, seeded as the
    linear backend's). Over each sample the voltages are held (clipped to each motor's
    ``voltage_limit``) and MuJoCo takes ``ts / substep`` steps.

    Parameters
    ----------
    motors
        The three drives (:class:`~resonant_ctrl.sim.MotorModel`: the plant's K, T and N, ts,
        voltage limit, encoder, noise, seed); only their parameters are used.
    arm
        The arm's geometry.
    body
        Masses, friction, gravity, rotor inertia and integration step; the defaults if omitted.

    Raises
    ------
    ValueError
        If there are not three motors, they disagree on ``ts``, or ``substep`` does not divide
        ``ts``.

    """

    def __init__(self, motors: Sequence[MotorModel], arm: ArmGeometry,
                 body: RigidArmParameters | None = None) -> None:
        """Generate and compile the model and put the arm at rest at ``q = 0``."""
        self.body = body or RigidArmParameters()
        self.arm = arm
        drives = tuple(motors)
        if len(drives) != 3:
            raise ValueError(f'motors must be three MotorModel (joint1..joint3), got '
                             f'{len(drives)}')
        sample_times = {motor.ts for motor in drives}
        if len(sample_times) != 1:
            raise ValueError(f'motors must share one ts, got {sorted(sample_times)}')
        self.ts = drives[0].ts
        substeps = round(self.ts / self.body.substep)
        if substeps < 1 or abs(substeps * self.body.substep - self.ts) > 1e-9 * self.ts:
            raise ValueError(f'substep = {self.body.substep!r} s must divide ts = {self.ts!r} s '
                             '(ts / substep a whole number >= 1)')
        self.substeps = int(substeps)
        self.drives = drives
        self.xml = rigid_arm_mjcf(arm, drives, self.body)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._ctrl = self.data.ctrl
        plants = tuple(motor.plant for motor in drives)
        self._ratios = tuple(plant.gear_ratio for plant in plants)
        self._limits = tuple(motor.voltage_limit for motor in drives)
        self._count_angles = tuple(motor.count_angle for motor in drives)
        self._noise_std = tuple(motor.noise_std for motor in drives)
        rotor = self.body.rotor_inertia
        # The motor's own terms, in joint coordinates: torque per volt, damping, armature.
        self._per_volt = tuple(p.gear_ratio * p.K * j / p.T for p, j in zip(plants, rotor))
        self._damping = tuple(p.gear_ratio ** 2 * j / p.T for p, j in zip(plants, rotor))
        self._armature = tuple(p.gear_ratio ** 2 * j for p, j in zip(plants, rotor))
        self._rngs: list[np.random.Generator | None] = [None, None, None]
        self._noise = [0.0, 0.0, 0.0]
        self._voltages = (0.0, 0.0, 0.0)
        self._load = (0.0, 0.0, 0.0)
        self._steps = 0
        self.reset_joints()

    # -- the JointDrives interface ---------------------------------------------------------

    def reset_joints(self, positions: Sequence[float] | None = None,
                     velocities: Sequence[float] | None = None) -> None:
        """
        Put the arm at ``positions`` with ``velocities``, zero the time, restart the noise.

        Parameters
        ----------
        positions
            Joint angles [rad]; zeros when omitted.
        velocities
            Joint velocities [rad/s]; zeros when omitted.

        Raises
        ------
        ValueError
            If a sequence does not have three finite entries.

        """
        q = [0.0] * 3 if positions is None else [float(v) for v in positions]
        v = [0.0] * 3 if velocities is None else [float(v) for v in velocities]
        if len(q) != 3 or len(v) != 3:
            raise ValueError('positions and velocities must have 3 entries each')
        if not all(math.isfinite(value) for value in q + v):
            raise ValueError(f'positions and velocities must be finite, got {q}, {v}')
        mujoco.mj_resetData(self.model, self.data)
        self._qpos[:] = q
        self._qvel[:] = v
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        self._voltages = (0.0, 0.0, 0.0)
        self._load = (0.0, 0.0, 0.0)
        self._rngs = [np.random.default_rng(motor.seed) if motor.noise_std > 0.0 else None
                      for motor in self.drives]
        self._draw_noise()

    def step(self, voltages: Sequence[float]) -> None:
        """
        Advance one sample with ``voltages`` held over it.

        Parameters
        ----------
        voltages
            One voltage per motor [V], clipped to each motor's ``voltage_limit``.

        Raises
        ------
        ValueError
            If there are not three voltages, or one is NaN (or infinite and not clipped).

        """
        if len(voltages) != 3:
            raise ValueError(f'voltages must have 3 entries, got {len(voltages)}')
        u = (self._clipped(0, voltages[0]), self._clipped(1, voltages[1]),
             self._clipped(2, voltages[2]))
        q0 = self._qpos.tolist()
        v0 = self._qvel.tolist()
        self._ctrl[:] = u
        mujoco.mj_step(self.model, self.data, self.substeps)
        self._finish(u, u, q0, v0)

    def step_segments(self, durations: Sequence[float],
                      voltages: Sequence[Sequence[float]]) -> None:
        """
        Advance one sample in which the voltages change (each held over its segment).

        Each segment of length ``d`` is integrated in ``ceil(d / substep)`` equal steps; one
        segment of length ``ts`` is :meth:`step`, bit for bit.

        Parameters
        ----------
        durations
            Segment lengths [s], ``>= 0``, summing to ``ts`` (to 1 ns).
        voltages
            For each segment, one voltage per motor [V].

        Raises
        ------
        ValueError
            If the lengths disagree, the durations do not sum to ``ts``, or a voltage is NaN.

        """
        if len(durations) != len(voltages):
            raise ValueError(f'{len(durations)} durations for {len(voltages)} voltage sets')
        if any(not d >= 0.0 for d in durations):
            raise ValueError(f'segment durations must be >= 0 s, got {list(durations)}')
        total = float(sum(durations))
        if abs(total - self.ts) > 1e-9:
            raise ValueError(f'segment durations must sum to ts = {self.ts} s, got {total}')
        if len(durations) == 1:
            self.step(voltages[0])
            return
        q0 = self._qpos.tolist()
        v0 = self._qvel.tolist()
        option = self.model.opt
        substep = self.body.substep
        mean = [0.0, 0.0, 0.0]
        u = self._voltages
        try:
            for duration, segment in zip(durations, voltages):
                if len(segment) != 3:
                    raise ValueError(f'voltages must have 3 entries, got {len(segment)}')
                u = (self._clipped(0, segment[0]), self._clipped(1, segment[1]),
                     self._clipped(2, segment[2]))
                if duration == 0.0:
                    continue
                count = max(1, math.ceil(duration / substep - 1e-9))
                option.timestep = duration / count
                self._ctrl[:] = u
                mujoco.mj_step(self.model, self.data, count)
                for joint in range(3):
                    mean[joint] += duration * u[joint]
        finally:
            option.timestep = substep
        self._finish(u, (mean[0] / total, mean[1] / total, mean[2] / total), q0, v0)

    def _finish(self, last: tuple[float, float, float], mean: Sequence[float],
                q0: Sequence[float], v0: Sequence[float]) -> None:
        """Compute the period's mean load torques, draw the noise, count the sample."""
        q = self._qpos.tolist()
        v = self._qvel.tolist()
        ts = self.ts
        # Momentum of each motor over the period: J_m N dq' = (K J_m/T) u - (J_m/T) N dq/ts
        # ... in joint terms; what is left is the arm's torque on the joint (links, friction).
        self._load = tuple(
            (self._per_volt[j] * mean[j] - self._damping[j] * (q[j] - q0[j]) / ts
             - self._armature[j] * (v[j] - v0[j]) / ts) / self._ratios[j]
            for j in range(3))
        self._voltages = last
        self._steps += 1
        self._draw_noise()

    def _clipped(self, joint: int, voltage: float) -> float:
        u = float(voltage)
        limit = self._limits[joint]
        if u > limit:
            return limit
        if u < -limit:
            return -limit
        if u - u != 0.0:
            raise ValueError(f'voltage must be finite (or clipped by voltage_limit), got {u!r}')
        return u

    def _draw_noise(self) -> None:
        for joint, rng in enumerate(self._rngs):
            if rng is not None:
                self._noise[joint] = self._noise_std[joint] * rng.standard_normal()
            else:
                self._noise[joint] = 0.0

    # -- state -----------------------------------------------------------------------------

    def soft_friction(self) -> tuple[float, tuple[float, ...]]:
        """
        Return the lead [s] and each joint's ``v_th`` [rad/s] of MuJoCo's joint friction.

        From the model's ``dof_frictionloss``, ``dof_invweight0``, ``dof_solref`` and
        ``dof_solimp``
        (:func:`~resonant_ctrl.controller.friction.soft_friction_parameters`): the
        ``friction_lead`` (plus one sample) and ``jointN.friction_velocity`` of the
        ``friction_shape: linear`` feedforward that matches it.
        """
        from resonant_ctrl.controller.friction import soft_friction_parameters
        model = self.model
        leads, widths = set(), []
        for i in range(model.nv):
            solref, solimp = model.dof_solref[i], model.dof_solimp[i]
            lead, (width,) = soft_friction_parameters(
                [float(model.dof_frictionloss[i])], [float(model.dof_invweight0[i])],
                float(solref[0]), float(solimp[0]), float(solimp[1]))
            leads.add(lead)
            widths.append(width)
        return max(leads), tuple(widths)

    @property
    def steps(self) -> int:
        """Count the samples since the last reset."""
        return self._steps

    @property
    def time(self) -> float:
        """Time since the last reset, ``steps * ts`` [s]."""
        return self._steps * self.ts

    @property
    def joint_positions(self) -> tuple[float, ...]:
        """Joint angles, the true values [rad]."""
        return tuple(self._qpos.tolist())

    @property
    def joint_velocities(self) -> tuple[float, ...]:
        """Joint velocities, the true values [rad/s]."""
        return tuple(self._qvel.tolist())

    @property
    def motor_angles(self) -> tuple[float, ...]:
        """Motor angles ``N q`` [rad]."""
        return tuple(n * q for n, q in zip(self._ratios, self._qpos.tolist()))

    @property
    def measured_joint_positions(self) -> tuple[float, ...]:
        """Measured joint angles: the motor angle plus noise, in whole counts, over ``N``."""
        out = []
        for joint, q in enumerate(self._qpos.tolist()):
            count_angle = self._count_angles[joint]
            noise = self._noise[joint]
            if count_angle is None and noise == 0.0:
                out.append(q)
                continue
            ratio = self._ratios[joint]
            angle = ratio * q + noise
            if count_angle is not None:
                angle = round(angle / count_angle) * count_angle
            out.append(angle / ratio)
        return tuple(out)

    @property
    def voltages(self) -> tuple[float, ...]:
        """Voltages applied over the last sample (the last segment's), after clipping [V]."""
        return self._voltages

    @property
    def load_torques(self) -> tuple[float, ...]:
        """
        Return the arm's torque on each motor shaft, the mean over the last sample [N m].

        ``tau_l = (tau_joint) / N``: the links' inertia, Coriolis and gravity torques and the
        joint friction (the paper's eq. 3 with friction) that the motor works against,
        from each motor's momentum balance over the sample; positive opposes a positive
        voltage. Zero before the first sample.
        """
        return self._load

    def tip_position(self) -> NDArray[np.float64]:
        """Return the MuJoCo model's ``tip`` site in the base frame [m]."""
        mujoco.mj_kinematics(self.model, self.data)
        return np.array(self.data.site(TIP_FRAME).xpos)
