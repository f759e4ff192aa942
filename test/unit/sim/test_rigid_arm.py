"""
The rigid arm in MuJoCo (``dynamics: mujoco``) against the package's own models.

Tolerance of the massless arm against the exact linear backend
---------------------------------------------------------------
With massless links, no gravity and no friction each joint of the MuJoCo model is
``theta' = omega``, ``omega' = (K u - omega) / T`` (``theta = N q``), the linear backend's
system, integrated by RK4 with ``n = ts / h`` steps of ``h`` per sample, ``u`` constant over
each. Write ``d = omega - K u`` and ``x = h / T``. Over one step the exact solution is
``d -> exp(-x) d`` and ``theta -> theta + K u h + T (1 - exp(-x)) d``; RK4 on this linear system
applies the degree-4 Taylor polynomial of ``exp(A h)``, ``A = [[0, 1], [0, -1/T]]``, whose
entries ``(A h)^j = [[0, h (-x)^(j-1)], [0, (-x)^j]]`` give

    d error per step      |P4(-x) - exp(-x)| |d|            = x^5 / 120 |d| (1 + O(x)),
    theta error per step  h |sum_{j<=3} (-x)^j/(j+1)! - (1 - exp(-x))/x| |d| = T x^5/120 |d|.

The error of ``omega`` decays with ``exp(-x)`` per step, so its sum is at most ``x^5/120 / (1 -
exp(-x)) ~ x^4 / 120`` times ``|d|``, and it feeds ``theta`` by ``h`` per step. Adding both
contributions over the run, the motor angles of the two backends differ by at most

    |theta_mujoco - theta_linear| <= 2 (x^4 / 120) integral |omega - K u| dt   (leading order),

with ``integral |d| dt = sum_k |omega_k - K u_k| T (1 - exp(-ts / T))`` exactly (``d`` decays
without changing sign inside a sample), computed from the linear run. At the default
``h = 0.25 ms``, ``x = 0.0443`` and ``x^4 / 120 = 3.2e-8``. The error is fourth order
(halving ``h`` divides it by 16, tested). Rounding (the joint angle accumulated over ``n``
steps per sample, ``2.2e-16`` relative each) and the mass floor of the "massless" links
(``MASS_FLOOR``, 1e-11 of the armature) are below 1e-12 rad over these runs and are added.
The bound is for the open loop (the same voltages); in the closed loop the controller acts on
the difference as on any plant error and corrects the drift, and the same bound is asserted.
"""

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from resonant_ctrl.config import load_run_config
from resonant_ctrl.config.files import ConfigError
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.kinematics.urdf import frame_poses, LINK_NAMES
from resonant_ctrl.loop.closed_loop import simulate
from resonant_ctrl.loop.plant import WallClockPlant
from resonant_ctrl.sim.motor import MotorBank
from resonant_ctrl.sim.rigid_arm import rigid_arm_mjcf, RigidArmBank
from resonant_ctrl.sim.rigid_body import gravity_torques, link_inertias, RigidArmParameters
from resonant_ctrl.study import simulate_config
from support import ROOT

CONFIG = ROOT / 'config' / 'tracking.yaml'
ARM = ArmGeometry()
MASSLESS = RigidArmParameters(link_density=0.0, payload_mass=0.0, gravity=0.0,
                              coulomb_friction=(0.0, 0.0, 0.0))
MASSLESS_OVERRIDES = {'motor_sim': {
    'dynamics': 'mujoco', 'rigid.link_density': 0.0, 'rigid.payload_mass': 0.0,
    'rigid.gravity': 0.0, 'rigid.coulomb_friction': [0.0, 0.0, 0.0]}}
POSES = [(0.0, 0.0, 0.0), (0.3, 0.5, -1.2), (-2.0, -0.7, 2.1), (1.1, 1.5, -0.4),
         (2.5, -1.4, -2.5)]


def paper_motors(ts=1e-3, **kwargs):
    return MotorBank.paper(ts, voltage_limit=24.0, **kwargs)


def rk4_bound(motors, voltages, start, substep):
    """Return the derived bound on |q_mujoco - q_linear| per joint [rad] and the linear run."""
    motors.reset_joints(start)
    integral = np.zeros(3)
    positions = []
    for u in voltages:
        for joint, motor in enumerate(motors.motors):
            plant = motor.plant
            decay = -math.expm1(-motor.ts / plant.T)
            integral[joint] += abs(motor.motor_speed - plant.K * u[joint]) * (plant.T * decay)
        motors.step(u)
        positions.append(motors.joint_positions)
    ratios = np.array([motor.plant.gear_ratio for motor in motors.motors])
    x = substep / motors.motors[0].plant.T
    steps = len(voltages) * round(motors.ts / substep)
    rounding = 2 * steps * 2.2e-16 * (np.max(np.abs(positions), axis=0) + 1.0)
    return 2.0 * (x ** 4 / 120.0) * integral / ratios * 1.05 + rounding + 1e-12, positions


@pytest.fixture(scope='module')
def linear_loop():
    """One loop of the default configuration with the linear motors: voltages and start."""
    config = load_run_config(CONFIG)
    run = simulate(config.ellipse, config.arm, config.bank_settings(), config.motor_bank(),
                   config.steps(1), config.start_positions())
    return run, config.start_positions()


# -- the model ----------------------------------------------------------------------------


def test_the_model_has_the_packages_kinematics():
    """The tip site is ArmGeometry.forward and each body frame the URDF's link frame."""
    bank = RigidArmBank(paper_motors().motors, ARM)
    rng = np.random.default_rng(7)
    for q in POSES + [tuple(rng.uniform(-2.5, 2.5, 3)) for _ in range(20)]:
        bank.reset_joints(q)
        assert np.max(np.abs(bank.tip_position() - ARM.forward(q))) < 1e-12
        poses = frame_poses(ARM, q)
        for name in LINK_NAMES:
            frame = bank.data.body(name)
            assert np.max(np.abs(frame.xpos - poses[name][:3, 3])) < 1e-12
            assert np.max(np.abs(frame.xmat.reshape(3, 3) - poses[name][:3, :3])) < 1e-12


def test_the_model_has_the_link_masses_and_the_motor_constants():
    body = RigidArmParameters()
    bank = RigidArmBank(paper_motors().motors, ARM, body)
    links = link_inertias(ARM, body)
    model = bank.model
    for index, (name, link) in enumerate(zip(LINK_NAMES, links)):
        assert model.body(name).mass[0] == link.mass
        np.testing.assert_array_equal(model.body(name).ipos, link.com)
        np.testing.assert_array_equal(model.body(name).inertia, link.inertia)
        ratio, jm = (185.0, 632.0, 140.0)[index], body.rotor_inertia[index]
        joint = model.joint(f'joint{index + 1}')
        assert model.dof_armature[joint.dofadr[0]] == pytest.approx(ratio ** 2 * jm, rel=1e-15)
        assert model.dof_damping[joint.dofadr[0]] == pytest.approx(
            ratio ** 2 * jm / 0.0056409, rel=1e-15)
        assert model.actuator_gear[index, 0] == pytest.approx(
            ratio * 22.515 * jm / 0.0056409, rel=1e-15)
    # Aluminium tubes 50 x 3 mm: 1.196 kg/m; the forearm carries the 0.5 kg payload.
    assert body.tube_mass_per_length == pytest.approx(2700 * math.pi * (0.025 ** 2 - 0.022 ** 2))
    assert links[2].mass == pytest.approx(0.4 * body.tube_mass_per_length + 0.5)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == 2.5e-4


def test_holding_torques_are_the_packages_gravity_torques():
    """At rest, the inverse dynamics of MuJoCo are gravity_torques (no MuJoCo) to 1e-9 N m."""
    for body in (RigidArmParameters(), RigidArmParameters(payload_mass=2.0, gravity=3.7,
                                                          link_density=7850.0)):
        frictionless = dataclasses.replace(body, coulomb_friction=(0.0, 0.0, 0.0))
        bank = RigidArmBank(paper_motors().motors, ARM, frictionless)
        model, data = bank.model, bank.data
        for q in POSES:
            bank.reset_joints(q)
            expected = gravity_torques(ARM, body, q)
            mujoco.mj_forward(model, data)
            assert np.max(np.abs(data.qfrc_bias - expected)) < 1e-9
            data.qacc[:] = 0.0
            mujoco.mj_inverse(model, data)
            assert np.max(np.abs(data.qfrc_inverse - expected)) < 1e-9
            # Held by exactly these actuator torques, the arm does not move.
            bank.step(expected / model.actuator_gear[:, 0])
            assert np.max(np.abs(np.array(bank.joint_positions) - q)) < 1e-12
            assert np.max(np.abs(bank.joint_velocities)) < 1e-10


def test_gravity_torques_match_the_closed_form():
    """The general formula against dV/dq written out for this arm."""
    body = RigidArmParameters(payload_mass=0.8)
    _, upper, forearm = link_inertias(ARM, body)
    g, l2 = body.gravity, ARM.upper_arm
    for q1, q2, q3 in POSES:
        c2, c23 = math.cos(q2), math.cos(q2 + q3)
        tau3 = g * forearm.mass * forearm.com[0] * c23
        tau2 = g * (upper.mass * upper.com[0] * c2 + forearm.mass * l2 * c2) + tau3
        np.testing.assert_allclose(gravity_torques(ARM, body, (q1, q2, q3)), (0.0, tau2, tau3),
                                   rtol=0, atol=1e-12)


# -- massless links: the paper's motors ---------------------------------------------------


def test_massless_arm_is_the_linear_motors_within_the_rk4_bound(linear_loop):
    """Open loop, the same voltages over one loop: within the derived bound (module doc)."""
    run, start = linear_loop
    bound, positions = rk4_bound(paper_motors(), run.voltages, start, MASSLESS.substep)
    bank = RigidArmBank(paper_motors().motors, ARM, MASSLESS)
    bank.reset_joints(start)
    worst = np.zeros(3)
    loads = 0.0
    for u, expected in zip(run.voltages, positions):
        bank.step(u)
        worst = np.maximum(worst, np.abs(np.array(bank.joint_positions) - expected))
        loads = max(loads, max(abs(t) for t in bank.load_torques))
    assert np.all(worst <= bound), (worst, bound)
    assert np.all(bound < 2e-9)
    # The momentum balance is exact for RK4 on this system: no load torque but rounding.
    assert loads < 1e-11


def test_the_error_against_the_linear_motors_is_fourth_order(linear_loop):
    run, start = linear_loop
    errors = []
    for substep in (5e-4, 2.5e-4):
        _, positions = rk4_bound(paper_motors(), run.voltages[:2000], start, substep)
        bank = RigidArmBank(paper_motors().motors, ARM,
                            dataclasses.replace(MASSLESS, substep=substep))
        bank.reset_joints(start)
        worst = 0.0
        for u, expected in zip(run.voltages[:2000], positions):
            bank.step(u)
            difference = np.subtract(bank.joint_positions, expected)
            worst = max(worst, float(np.max(np.abs(difference))))
        errors.append(worst)
    assert 16.0 * 0.8 < errors[0] / errors[1] < 16.0 * 1.25


def test_massless_closed_loop_is_the_linear_closed_loop():
    """Three loops of the graph's computation: the same positions and Table 1 to the bound."""
    rigid, period = simulate_config(CONFIG, 3, overrides=MASSLESS_OVERRIDES)
    linear, _ = simulate_config(CONFIG, 3)
    bound, _ = rk4_bound(paper_motors(), linear.voltages, linear.positions[0],
                         MASSLESS.substep)
    assert np.all(np.max(np.abs(rigid.positions - linear.positions), axis=0) <= bound)
    # |dp/dq_i| <= l2 + l3 for every joint: the tip moves at most reach_max times the angles.
    np.testing.assert_allclose(rigid.max_error_per_loop(period),
                               linear.max_error_per_loop(period), rtol=0,
                               atol=ARM.reach_max * float(np.sum(bound)))
    assert np.max(np.abs(rigid.load_torques)) < 1e-11
    assert not np.any(linear.load_torques)


# -- the interface ------------------------------------------------------------------------


def test_lockstep_runs_are_bit_identical():
    overrides = {'motor_sim': {'dynamics': 'mujoco'}}
    first, _ = simulate_config(CONFIG, 0.3, overrides=overrides)
    second, _ = simulate_config(CONFIG, 0.3, overrides=overrides)
    for name in ('positions', 'voltages', 'load_torques', 'actual_tip'):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name


def test_one_segment_is_a_step_and_segments_integrate_the_held_voltages():
    a = RigidArmBank(paper_motors().motors, ARM)
    b = RigidArmBank(paper_motors().motors, ARM)
    for bank in (a, b):
        bank.reset_joints(POSES[1])
    for k in range(50):
        u = (math.sin(k / 7), 2 * math.cos(k / 5), -1.0)
        a.step(u)
        b.step_segments([1e-3], [u])
        assert a.joint_positions == b.joint_positions and a.load_torques == b.load_torques
    # Massless: a sample split at 0.3 ms is the linear model's exact segments to the bound.
    linear = paper_motors()
    rigid = RigidArmBank(paper_motors().motors, ARM, MASSLESS)
    for bank in (linear, rigid):
        bank.reset_joints(POSES[1])
    for k in range(200):
        segments = ((1.0, -3.0, 2.0), (4.0 * math.sin(k / 9), 1.0, -2.0))
        linear.step_segments((3e-4, 7e-4), segments)
        rigid.step_segments((3e-4, 7e-4), segments)
    assert np.max(np.abs(np.subtract(rigid.joint_positions, linear.joint_positions))) < 1e-10
    assert rigid.voltages == segments[1]
    with pytest.raises(ValueError, match='sum to ts'):
        rigid.step_segments((3e-4, 3e-4), segments)


def test_the_wall_clock_plant_drives_the_rigid_arm():
    bank = RigidArmBank(paper_motors().motors, ARM)
    bank.reset_joints(POSES[1])
    reference = RigidArmBank(paper_motors().motors, ARM)
    reference.reset_joints(POSES[1])
    plant = WallClockPlant(bank, 10_000_000)
    plant.command((0.5, -0.5, 0.25), 10_000_000)  # from the first grid instant on
    assert plant.advance(15_000_000) == 5
    for _ in range(5):
        reference.step((0.5, -0.5, 0.25))
    assert bank.joint_positions == reference.joint_positions


def test_encoder_and_noise_are_the_linear_backends():
    # The same seeded noise sequence on each motor angle.
    linear = paper_motors(noise_std=1e-3, seed=5)
    rigid = RigidArmBank(paper_motors(noise_std=1e-3, seed=5).motors, ARM, MASSLESS)
    for bank in (linear, rigid):
        bank.reset_joints(POSES[1])
    for k in range(100):
        for bank in (linear, rigid):
            bank.step((1.0, -1.0, 0.5))
        np.testing.assert_allclose(
            np.subtract(rigid.measured_joint_positions, rigid.joint_positions),
            np.subtract(linear.measured_joint_positions, linear.joint_positions),
            rtol=0, atol=1e-14)
    # Whole counts of the motor angle.
    kwargs = {'encoder_counts_per_rev': 4096, 'noise_std': 1e-3, 'seed': 5}
    linear = paper_motors(**kwargs)
    rigid = RigidArmBank(paper_motors(**kwargs).motors, ARM, MASSLESS)
    for bank in (linear, rigid):
        bank.reset_joints(POSES[1])
    for k in range(100):
        for bank in (linear, rigid):
            bank.step((1.0, -1.0, 0.5))
        for joint, ratio in enumerate((185.0, 632.0, 140.0)):
            count = 2 * math.pi / 4096
            measured = rigid.measured_joint_positions[joint] * ratio
            assert abs(measured / count - round(measured / count)) < 1e-6
            assert abs(measured - linear.measured_joint_positions[joint] * ratio) <= count * (
                1 + 1e-9)


def test_gravity_loads_the_motors_with_the_reflected_holding_torque():
    """At rest, held by its gravity torques, the load on each motor is tau_g / N."""
    body = RigidArmParameters(coulomb_friction=(0.0, 0.0, 0.0))
    bank = RigidArmBank(paper_motors().motors, ARM, body)
    q = POSES[1]
    bank.reset_joints(q)
    hold = gravity_torques(ARM, body, q)
    bank.step(hold / bank.model.actuator_gear[:, 0])
    np.testing.assert_allclose(bank.load_torques, hold / (185.0, 632.0, 140.0), rtol=0,
                               atol=1e-9)


# -- parameters ---------------------------------------------------------------------------


@pytest.mark.parametrize('field, value, message', [
    ('link_wall', 0.03, 'link_wall must be <= link_radius'),
    ('link_density', -1.0, 'link_density must be >= 0'),
    ('coulomb_friction', (0.1, -0.1, 0.1), 'coulomb_friction must be three numbers >= 0'),
    ('rotor_inertia', (1e-5, 0.0, 1e-5), r'rotor_inertia must be three numbers > 0'),
    ('viscous_friction', (1.0, 2.0), 'viscous_friction must be three numbers'),
    ('substep', 0.0, 'substep must be > 0'),
])
def test_bad_rigid_parameters_are_refused_naming_them(field, value, message):
    with pytest.raises(ValueError, match=message):
        RigidArmParameters(**{field: value})


def test_a_substep_that_does_not_divide_ts_is_refused():
    with pytest.raises(ValueError, match='substep = 0.0003 s must divide ts'):
        RigidArmBank(paper_motors().motors, ARM, RigidArmParameters(substep=3e-4))
    with pytest.raises(ConfigError, match=r'motor_sim: rigid.substep = 0.0003 s must divide ts'):
        load_run_config(CONFIG, {'motor_sim': {'dynamics': 'mujoco', 'rigid.substep': 3e-4}})
    with pytest.raises(ConfigError, match='rigid.link_wall must be <= link_radius'):
        load_run_config(CONFIG, {'motor_sim': {'rigid.link_wall': 0.05}})
    with pytest.raises(ConfigError, match='dynamics.*must be one of linear, mujoco'):
        load_run_config(CONFIG, {'motor_sim': {'dynamics': 'bullet'}})


def test_the_default_run_stays_on_the_linear_motors():
    config = load_run_config(CONFIG)
    assert config.simulator.dynamics == 'linear'
    assert isinstance(config.motor_bank(), MotorBank)
    rigid = load_run_config(CONFIG, {'motor_sim': {'dynamics': 'mujoco'}})
    assert isinstance(rigid.motor_bank(), RigidArmBank)
    assert 'integrator="RK4"' in rigid_arm_mjcf(ARM, paper_motors().motors)


def test_soft_friction_is_the_models_frictionloss_constraint():
    config = load_run_config(ROOT / 'config' / 'tracking.yaml',
                             {'motor_sim': {'dynamics': 'mujoco'}})
    bank = config.motor_bank()
    lead, widths = bank.soft_friction()
    model = bank.model
    b = 2.0 / (model.dof_solimp[0][1] * model.dof_solref[0][0])
    assert lead == pytest.approx(0.0095, rel=1e-12) and lead == pytest.approx(1.0 / b)
    expected = [tau * (1 - 0.9) / 0.9 * w / b
                for tau, w in zip(model.dof_frictionloss, model.dof_invweight0)]
    assert widths == pytest.approx(expected, rel=1e-12)
    assert widths == pytest.approx((7.9436e-4, 4.6484e-4, 1.64256e-3), rel=1e-4)
