"""
H = 1..5 resonant pairs: the exact design, the cascade, its poles, its loop, its run-time path.

The parallel form (eq. 10) is kept for H <= 2 and checked bit for bit against the values of the
previous implementation; H = 3..5 run as a cascade (docs/design.md, section 6).
"""

import copy
from fractions import Fraction
import math

import mpmath
import numpy as np
import pytest
from resonant_ctrl.controller import (
    default_tracking_gain, design_resonant, design_robustness, DiscreteController, discretize,
    MotorPlant, PAPER_GEAR_RATIOS, PAPER_K, PAPER_T)
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning
from resonant_ctrl.controller.design import target_denominator
from resonant_ctrl.controller.discrete import _saturated_mode_spectral_radius
from resonant_ctrl.controller.discretize import (
    _build, _zoh_plant, closed_loop_poles, default_structure, sampled_loop_radius)
from resonant_ctrl.controller.exact import _reduce, exact_design
from resonant_ctrl.controller.robustness import sampled_sensitivity_peak
from resonant_ctrl.sim.motor import MotorBank
from support.loops import close_loop

W0 = 1.297
TS = 1e-3
LAM = 10 * PAPER_T
PLANT = MotorPlant(PAPER_K, PAPER_T)
ALL = (1, 2, 3, 4, 5)


@pytest.fixture(scope='module')
def designs():
    return {h: design_resonant(PLANT, LAM, W0, h) for h in ALL}


@pytest.fixture(scope='module')
def discretes(designs):
    return {h: discretize(designs[h], TS) for h in ALL}


def mp(x):
    if isinstance(x, Fraction):
        return mpmath.mpf(x.numerator) / x.denominator
    return mpmath.mpf(float(x))


def test_parallel_up_to_two_pairs_cascade_from_three(discretes):
    assert [discretes[h].structure for h in ALL] == ['parallel'] * 2 + ['cascade'] * 3
    assert [default_structure(h) for h in ALL] == [d.structure for d in discretes.values()]
    assert all(len(discretes[h].marginal) == h + 1 for h in ALL)
    assert [type(DiscreteController(discretes[h])).__name__ for h in (2, 3)] == [
        'DiscreteController', 'CascadeController']


# --- the continuous design --------------------------------------------------------------------

@pytest.mark.parametrize('harmonics', [3, 4, 5])
def test_interpolation_conditions_hold_exactly(harmonics):
    exact = exact_design(PAPER_K, PAPER_T, LAM, W0, harmonics)
    n, d = exact.numerator, exact.target
    f = [a - b for a, b in zip(d, n + (Fraction(0),) * (len(d) - len(n)))]
    assert f[0] == 0 and f[1] == 0  # F(0) = F'(0) = 0: a double zero of 1 - T at s = 0
    for x in exact.xs:  # F(±i k ω0) = 0: F mod (s² + k²ω0²) vanishes
        assert _reduce(tuple(f), x) == (0, 0)
    t = exact.T
    assert sum(c * (-1 / t) ** j for j, c in enumerate(n)) == 0  # N(-1/T) = 0
    # The closed loop with the plant has exactly the target polynomial: K D(s).
    assert exact.characteristic() == tuple(exact.K * c for c in d)


@pytest.mark.parametrize('harmonics', ALL)
def test_rounded_design_has_the_target_characteristic_polynomial(designs, harmonics):
    design = designs[harmonics]
    loop = np.polyadd(np.polymul(design.den, [PAPER_T, 1.0, 0.0]), PAPER_K * design.num)
    target = PAPER_K * target_denominator(PAPER_T, LAM, harmonics)
    assert np.max(np.abs(loop / target - 1.0)) < 1e-15  # measured <= 4.7e-16
    exact = [float(e) for e in exact_design(PAPER_K, PAPER_T, LAM, W0, harmonics).etas]
    if harmonics <= 2:  # the float64 solvers, kept as they were: within an ulp
        assert design.etas.values == pytest.approx(exact, rel=3e-16, abs=0.0)
    else:
        assert list(design.etas.values) == exact  # solved exactly, rounded once


@pytest.mark.parametrize('harmonics', [3, 4, 5])
def test_marginal_factors_and_residues_reproduce_the_controller(designs, harmonics):
    design = designs[harmonics]
    exact = design.exact()
    g, factors = exact.factors()
    b1, r = exact.lag()
    integrator, residues = exact.residues()
    with mpmath.workdps(40):
        num = [mp(c) for c in exact.numerator]
        den = [mp(c) for c in exact.denominator]
        for w in (0.37, 3.0, 17.7, 250.0, 3000.0):
            s = mpmath.mpc(0, w)
            c = mpmath.polyval(num, s, asc=True) / mpmath.polyval(den, s, asc=True)
            product = mp(g) / s
            for (alpha, beta), x in zip(factors, exact.xs):
                product *= (s * s + mp(alpha) * s + mp(beta)) / (s * s + mp(x))
            cascade = mp(b1) + mp(r) / (s + mp(exact.lag_pole)) + product
            # The factors are rounded once: the cascade is C(s) to float64 accuracy.
            assert abs(cascade / c - 1) < 1e-14
            parallel = mp(b1) + mp(r) / (s + mp(exact.lag_pole)) + mp(integrator) / s + sum(
                (mp(c1) * s + mp(c0)) / (s * s + mp(x)) for (c1, c0), x in zip(residues, exact.xs))
            assert abs(parallel / c - 1) < 1e-20  # exact residues: the same C(s)
            # ... but the branches are up to 1e14 times larger than C: useless in float64.
    pf = design.parallel()
    branches = max(abs(pf.integrator), abs(pf.res_c1), abs(pf.res_c0))
    assert branches > {3: 1e11, 4: 1e14, 5: 1e17}[harmonics]


# --- the discrete controller ------------------------------------------------------------------

@pytest.mark.parametrize('harmonics', ALL)
@pytest.mark.parametrize('method', ['tustin_prewarp', 'matched', 'tustin'])
def test_resonant_poles_are_on_the_unit_circle_at_k_omega0_ts(designs, harmonics, method):
    discrete = discretize(designs[harmonics], TS, method)
    assert discrete.integrator.a1 == -1.0 and discrete.integrator.a2 == 0.0  # z = 1 exactly
    with mpmath.workdps(40):
        for k, section in enumerate(discrete.marginal[1:], start=1):
            # z² + a1 z + 1: the roots' product is a2 = 1 exactly, so |z| = 1 exactly.
            assert section.a2 == 1.0
            angle = mpmath.acos(-mp(section.a1) / 2)
            w = k * W0
            expected = (2 * mpmath.atan(mp(w) * mp(TS) / 2) if method == 'tustin'
                        else mp(w) * mp(TS))
            assert abs(angle - expected) < 1e-12
            roots = np.roots([1.0, section.a1, section.a2])  # and a float64 root finder agrees
            assert np.max(np.abs(np.abs(roots) - 1.0)) < 1e-12
            assert np.max(np.abs(np.abs(np.angle(roots)) - float(expected))) < 1e-12


# Ms of the continuous design and of the loop sampled at 1 kHz with the ZOH motor (the hold's
# half-sample lag at the lag pole's frequency, 567 to 1985 rad/s, is what H costs at 1 kHz).
MS = {1: (1.3602, 1.544), 2: (1.6015, 2.184), 3: (1.8141, 3.088), 4: (2.0051, 4.581),
      5: (2.1798, 7.771)}


def mp_closed_loop_radius(discrete):
    """Return the sampled loop's spectral radius from its polynomial at 50 digits."""
    def mul(a, b):
        out = [mpmath.mpf(0)] * (len(a) + len(b) - 1)
        for i, u in enumerate(a):
            for j, v in enumerate(b):
                out[i + j] += u * v
        return out

    def add(a, b):
        n = max(len(a), len(b))
        return [(a[i] if i < len(a) else 0) + (b[i] if i < len(b) else 0) for i in range(n)]

    def frac(section):
        return ([mp(section.b0), mp(section.b1), mp(section.b2)],
                [mpmath.mpf(1), mp(section.a1), mp(section.a2)])

    with mpmath.workdps(50):
        fracs = [frac(s) for s in discrete.marginal]
        num, den = fracs[0]
        for n2, d2 in fracs[1:]:
            num, den = ((mul(num, n2), mul(den, d2)) if discrete.structure == 'cascade'
                        else (add(mul(num, d2), mul(n2, den)), mul(den, d2)))
        ln, ld = frac(discrete.lag)
        num, den = add(mul(num, ld), mul(ln, den)), mul(den, ld)
        p_num, p_den = (list(map(mp, v)) for v in _zoh_plant(discrete))
        char = add(mul(den, p_den), mul(num, p_num))
        while char[-1] == 0:
            char.pop()
        roots = mpmath.polyroots(char, maxsteps=300, extraprec=300, asc=True)
        # char is in powers of 1/z: its roots are 1/z.
        return float(max(1 / abs(x) for x in roots))


@pytest.mark.parametrize('harmonics', ALL)
def test_closed_loop_with_the_zoh_motor_is_stable_and_ms_is_reported(
        designs, discretes, harmonics):
    discrete = discretes[harmonics]
    poles = closed_loop_poles(discrete)
    assert len(poles) == 3 + 2 + 2 * harmonics  # motor (with the hold's delay) + controller
    radius = float(np.max(np.abs(poles)))
    assert radius < 1.0
    # The slowest closed-loop pole is the double pole at -1/λ: e^{-Ts/λ} = 0.98243.
    assert radius == pytest.approx(math.exp(-TS / LAM), abs=5e-4)
    # The double pole at e^{-Ts/λ} splits by ~sqrt(eps) in any float64 root finder; the
    # parallel form's polynomial (kept for H <= 2) is within 1e-6, the state space 2e-9.
    assert sampled_loop_radius(discrete) == pytest.approx(radius, abs=1e-6)
    if harmonics in (1, 2, 3, 5):
        assert radius == pytest.approx(mp_closed_loop_radius(discrete), abs=5e-9)
    ms, sampled = MS[harmonics]
    assert design_robustness(designs[harmonics]).Ms.value == pytest.approx(ms, abs=1e-4)
    assert sampled_sensitivity_peak(discrete).value == pytest.approx(sampled, abs=2e-3)


def test_cascade_runs_as_its_state_space(discretes):
    rng = np.random.default_rng(5)
    errors = rng.standard_normal(300) * 1e-3
    for h in ALL:
        discrete = discretes[h]
        controller = DiscreteController(discrete, anti_windup='none')
        a, b, c, d = discrete.state_space()
        x = np.zeros(a.shape[0])
        for e in errors:
            expected = float((c @ x)[0] + d[0, 0] * e)
            # Rounding differs between the two forms and the resonators amplify it by 1/θ².
            assert controller.step(e) == pytest.approx(expected, rel=1e-7, abs=1e-12)
            x = a @ x + b[:, 0] * e
            state = controller.state()
            assert np.allclose(x, state[:4] + state[5:], rtol=1e-7, atol=1e-15)


def test_the_cascade_is_the_per_section_discretisation_of_the_exact_controller(designs,
                                                                               discretes):
    w = np.logspace(-1, math.log10(3000.0), 300)
    w = w[np.min(np.abs(w[:, None] - W0 * np.arange(1, 6)), axis=1) > 1e-2]
    for h in (3, 4, 5):
        design, discrete = designs[h], discretes[h]
        exact = design.exact()
        b1, r = exact.lag()
        with mpmath.workdps(60):
            p = exact.marginal_numerator()
            roots = mpmath.polyroots([mp(c) for c in p], maxsteps=400, extraprec=500,
                                     asc=True)
            g = mp(p[-1]) / mp(exact.K * exact.q1)
            # The exact zeros, each resonant section prewarped at its own k ω0.
            zeros = sorted(roots, key=lambda q: abs(q))
            pairs = []
            for q in zeros:
                if mpmath.im(q) > 0:
                    pairs.append((-2 * mpmath.re(q), abs(q) ** 2))
            pairs.sort(key=lambda ab: ab[1])
            assert len(pairs) == h  # all complex here
            # What does not depend on ω, once: the prewarping factor of each k ω0, the exact
            # and the float64 section poles, the float64 coefficients.
            warp = [mp(k * W0) / mpmath.tan(mp(k * W0) * TS / 2) for k in range(1, h + 1)]
            # With the pole the float64 a1 puts (1e-13 rad off: tested above), so that the
            # comparison near the resonances sees the rest of the rounding.
            sections = [(alpha, beta, mp(k * W0) ** 2, -2 * mpmath.cos(mp(k * W0) * TS),
                         mp(discrete.marginal[k].a1))
                        for k, (alpha, beta) in enumerate(pairs, start=1)]
            coefficients = [(mp(q.b0), mp(q.b1), mp(q.b2), mp(q.a1), mp(q.a2))
                            for q in discrete.marginal]
            lag = discrete.lag
            lag_b0, lag_b1, lag_a1 = mp(lag.b0), mp(lag.b1), mp(lag.a1)
            worst = 0.0
            for omega in w:
                z = mpmath.exp(mpmath.mpc(0, omega * TS))
                below, above = z - 1, z + 1
                s1 = warp[0] * below / above
                product = g / s1
                for c, (alpha, beta, resonance, exact_a1, a1) in zip(warp, sections):
                    s = c * below / above
                    product *= (s * s + alpha * s + beta) / (s * s + resonance)
                    product *= (1 + exact_a1 / z + 1 / z ** 2) / (1 + a1 / z + 1 / z ** 2)
                reference = mp(b1) + mp(r) / (s1 + mp(exact.lag_pole)) + product
                # The float64 sections, evaluated exactly: their coefficients' rounding only.
                x = 1 / z
                values = [(b0 + x * (b1_ + x * b2)) / (1 + x * (a1 + x * a2))
                          for b0, b1_, b2, a1, a2 in coefficients]
                got = values[0]
                for v in values[1:]:
                    got *= v
                got += (lag_b0 + x * lag_b1) / (1 + x * lag_a1)
                worst = max(worst, float(abs(got - reference) / abs(reference)))
        assert worst < 1e-10, h  # measured 2e-12
    # The parallel branches, even discretised from exactly rounded residues, lose C: at H = 3
    # the float64 sum and the per-branch warping leave no correct digit.
    # Up to 300 rad/s (past the Ms peak's band) the cascade is C(s) to the Tustin warping.
    w = w[w <= 300.0]
    parallel = _build(designs[3], TS, 'tustin_prewarp', 'parallel')
    c = designs[3].frequency_response(1j * w)
    assert np.max(np.abs(parallel.frequency_response(w) / c - 1)) > 1.0
    assert np.max(np.abs(discretes[3].frequency_response(w) / c - 1)) < 0.06


# --- H = 1 and 2 as before --------------------------------------------------------------------

# The previous implementation's values (main before H = 3..5), bit for bit.
PREVIOUS = {
    1: ((40.745024226692976, 40.745024226692976, 0.0, -1.0, 0.0),
        (24.688442201930968, -19.597536160465207, 0.0, -0.5580659380096765, 0.0),
        (-40.35097769161523, 0.009148762076693651, 40.360126453691926, -1.9999983177912357,
         1.0)),
    2: ((117107.43534579776, 117107.43534579776, 0.0, -1.0, 0.0),
        (68.74882095307174, -49.9264256221253, 0.0, -0.36900089808496156, 0.0),
        (-154202.2406675475, 38.16903070634063, 154240.40969825382, -1.9999983177912357, 1.0),
        (37097.27119739261, -37.96076999469869, -37135.231967387306, -1.999993271167773,
         1.0)),
}
PREVIOUS_GAIN = {1: 0.09689906572784525, 2: 0.033269294413337425}
PREVIOUS_ETAS = {
    1: (0.13538160000000002, 0.005917928988737161, 9.404979560255165e-05,
        3.655058778301424e-07),
    2: (0.14666340000000003, 0.00747764172071712, 0.00016513267886044303,
        1.9387902091498303e-06, 1.3169523290811363e-08, 3.547048823337724e-11),
}


#: How far from the recorded values a float may be [units in the last place]: the linear solve
#: goes through OpenBLAS, whose kernel depends on the CPU (DYNAMIC_ARCH); measured 1 ULP on
#: one of 22 numbers between two machines.
MAX_ULP = 2


@pytest.mark.parametrize('harmonics', [1, 2])
def test_one_and_two_pairs_are_the_previous_implementation_to_rounding(
        designs, discretes, harmonics):
    np.testing.assert_array_max_ulp(np.array(designs[harmonics].etas.values),
                                    np.array(PREVIOUS_ETAS[harmonics]), maxulp=MAX_ULP)
    sections = [(s.b0, s.b1, s.b2, s.a1, s.a2) for s in discretes[harmonics].sections]
    np.testing.assert_array_max_ulp(np.array(sections), np.array(PREVIOUS[harmonics]),
                                    maxulp=MAX_ULP)
    np.testing.assert_array_max_ulp(default_tracking_gain(discretes[harmonics]),
                                    PREVIOUS_GAIN[harmonics], maxulp=MAX_ULP)


def test_the_cascade_of_one_and_two_pairs_is_the_same_controller(designs, discretes):
    w = np.logspace(-1, math.log10(3000.0), 300)
    for h, tolerance in ((1, 1e-9), (2, 0.015)):
        cascade = discretize(designs[h], TS, structure='cascade')
        parallel = discretes[h]
        assert cascade.poles() == pytest.approx(parallel.poles(), abs=1e-15)
        difference = np.max(np.abs(cascade.frequency_response(w)
                                   / parallel.frequency_response(w) - 1))
        # H = 1: one prewarp constant, the same transfer function (to float64 rounding of
        # the parallel branches, which cancel 127-fold). H = 2: the parallel form warps the
        # integrator by ω0's constant and the second pair by 2ω0's, 1.4 % apart near 3 kHz.
        assert difference < tolerance


# --- the controller at run time ---------------------------------------------------------------

def settings(harmonics=1, lam=LAM):
    return BankSettings(
        tuple(JointTuning(MotorPlant(PAPER_K, PAPER_T, gear), lam, 24.0)
              for gear in PAPER_GEAR_RATIOS),
        W0, TS, 'tustin_prewarp', 'back_calculation', harmonics)


def reference(k):
    """Joint setpoints [rad]: an offset and harmonics 1..5 (small: no saturation)."""
    t = k * TS
    return tuple(0.1 * j + 0.01 * math.sin(W0 * t + j)
                 + sum(0.002 / h * math.cos(h * W0 * t - j) for h in range(2, 6))
                 for j in range(3))


def run(bank, steps, first=0, motors=None):
    """Close the loop of ``bank`` on :func:`reference`; return errors, voltages and motors."""
    return close_loop(bank, reference, steps, first, motors, TS)


def test_five_pairs_track_a_five_harmonic_reference_to_rounding():
    errors, voltages, _ = run(ControllerBank(settings(5)), 6000)
    assert np.max(np.abs(voltages)) < 24.0, 'the test is about the linear loop'
    steady = np.max(np.abs(errors[5000:]))
    assert steady < 1e-14  # rad (measured 3e-17; the amplitudes are 1e-2 to 4e-4 rad)
    errors, _, _ = run(ControllerBank(settings(3)), 6000)
    assert np.max(np.abs(errors[5000:])) > 1e3 * max(steady, 1e-17)  # 4ω0, 5ω0 remain


def test_retuning_cascades_is_bumpless_and_stays_in_the_steady_state():
    bank = ControllerBank(settings(3))
    _, _, motors = run(bank, 4000)
    k = 4000
    for new, settle in ((settings(3, 12 * PAPER_T), 1e-12), (settings(5), 1e-12),
                        (settings(2), None), (settings(4), 1e-12)):
        old = copy.deepcopy(bank)
        fresh = bank.retuned(new)
        setpoint, measured = reference(k), motors.measured_joint_positions
        expected = old.update(setpoint, measured)
        got = list(fresh.update(setpoint, measured))
        assert got == pytest.approx(expected, rel=0.0, abs=1e-9)
        motors.step(got)
        errors, _, motors = run(fresh, 3000, first=k + 1, motors=motors)
        k += 3001
        if settle is not None:
            # The marginal sections continue the old output pole by pole: no transient.
            assert np.max(np.abs(errors)) < 1e-9
            assert np.max(np.abs(errors[-500:])) < settle
        bank = fresh


def test_the_modal_state_does_not_depend_on_the_realisation(designs, discretes):
    rng = np.random.default_rng(3)
    errors = rng.standard_normal(2000) * 1e-3
    parallel = DiscreteController(discretes[2], anti_windup='none')
    cascade = DiscreteController(discretize(designs[2], TS, structure='cascade'),
                                 anti_windup='none')
    for e in errors:
        parallel.step(e)
        cascade.step(e)
    a, b = np.array(parallel.modal_state()), np.array(cascade.modal_state())
    assert np.max(np.abs(a - b) / np.abs(a)) < 1e-9
    # Carrying a cascade's state over to a copy of itself is exact (40-digit map).
    five = DiscreteController(discretes[5], anti_windup='none')
    for e in errors:
        five.step(e)
    copy_ = DiscreteController(discretes[5], anti_windup='none')
    copy_.carry_over(five)
    assert copy_.state() == pytest.approx(five.state(), rel=1e-15, abs=0.0)


@pytest.mark.parametrize('harmonics', [3, 4, 5])
def test_cascade_anti_windup(discretes, harmonics):
    discrete = discretes[harmonics]
    gain = default_tracking_gain(discrete)
    assert _saturated_mode_spectral_radius(discrete, gain) < 1.0
    held = DiscreteController(discrete, 24.0, 'conditional')
    held.step(1e-3)
    before = held.state()
    assert held.step(1.0) == 24.0  # saturated, the error pushing further: the chain holds
    after = held.state()
    assert after[0] == before[0] and after[2:4] == before[2:4] and after[5:] == before[5:]
    # A saturating start (the error of a 0.2 rad step at the motor) recovers and tracks.
    controller = DiscreteController(discrete, 24.0)
    motors = MotorBank.paper(TS, voltage_limit=24.0)
    target = 0.2
    for _ in range(6000):
        error = PAPER_GEAR_RATIOS[0] * (target - motors.measured_joint_positions[0])
        motors.step([controller.step(error), 0.0, 0.0])
    assert abs(target - motors.measured_joint_positions[0]) < 1e-9
