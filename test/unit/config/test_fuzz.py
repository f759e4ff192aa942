"""
Property-based tests (hypothesis) of the validators, the message checks and the controller.

Random values of any type reach the validators: they either return a value of the spec's type
within its bounds, or raise ``ValueError`` (never anything else). Random messages reach the
joint-array conversion of the nodes: it accepts exactly what its reason function calls fine.
Random finite errors within ``MAX_ERROR`` drive every discrete controller: the output is always
finite and within the voltage limit; non-finite or larger errors raise the documented error.
"""

import copy
import math

from hypothesis import assume, given, HealthCheck, settings, strategies as st
import pytest
from resonant_ctrl.config import check_sections, ConfigError
from resonant_ctrl.controller import design_resonant, discretize, METHODS, MotorPlant
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning
from resonant_ctrl.controller.discrete import ANTI_WINDUP_MODES, DiscreteController, MAX_ERROR
from resonant_ctrl.kinematics.arm import ArmGeometry, UnreachableError
from resonant_ctrl.monitoring import (
    JOINT_NAMES, joint_positions, joint_problem, StampGate, VALUE_LIMIT)
from resonant_ctrl.params import NODE_PARAMETERS, ParamSpec
from resonant_ctrl.validation import require_finite, require_positive, require_real

FAST = settings(max_examples=100, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
ANY = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**30, max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.one_of(st.floats(allow_nan=True), st.integers(-10**6, 10**6), st.booleans(),
                       st.text(max_size=3)), max_size=5),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
ALL_SPECS = [spec for specs in NODE_PARAMETERS.values() for spec in specs]


def _within(spec, number):
    if spec.low is not None:
        assert number > spec.low if spec.exclusive_low else number >= spec.low
    if spec.high is not None:
        assert number <= spec.high


@FAST
@given(spec=st.sampled_from(ALL_SPECS), value=ANY)
def test_paramspec_validate_returns_a_valid_value_or_raises_value_error(spec, value):
    try:
        result = spec.validate(value)
    except ValueError as error:
        assert spec.name in str(error) and 'is invalid: must be' in str(error)
        return
    if spec.kind is list:
        assert isinstance(result, list)
        if spec.length:
            assert len(result) == spec.length
        for item in result:
            if isinstance(item, float):  # string lists hold strings
                assert math.isfinite(item)
                _within(spec, item)
    else:
        assert type(result) is spec.kind
        if spec.kind in (int, float):
            assert math.isfinite(result)
            _within(spec, result)
        if spec.choices:
            assert result in spec.choices
    assert spec.validate(result) == result  # idempotent


@FAST
@given(low=st.floats(-1e6, 1e6), span=st.floats(0, 1e6), exclusive=st.booleans(),
       value=st.floats(allow_nan=True, allow_infinity=True))
def test_paramspec_bounds_are_exactly_the_documented_ones(low, span, exclusive, value):
    spec = ParamSpec('x', low + span, '', low=low, high=low + span, exclusive_low=exclusive)
    ok = math.isfinite(value) and (value > low if exclusive else value >= low) and (
        value <= low + span)
    if ok:
        assert spec.validate(value) == value
    else:
        with pytest.raises(ValueError, match='x = '):
            spec.validate(value)


@FAST
@given(value=ANY)
def test_validation_helpers_return_floats_or_raise_value_error(value):
    for check, accepts in ((require_real, lambda x: not math.isnan(x)),
                           (require_finite, math.isfinite),
                           (require_positive, lambda x: math.isfinite(x) and x > 0)):
        try:
            result = check('q', value)
        except ValueError as error:
            assert str(error).startswith('q must be')
            continue
        assert isinstance(result, float) and accepts(result)


NAMES = st.one_of(st.permutations(JOINT_NAMES),
                  st.lists(st.sampled_from(JOINT_NAMES + ['joint4', '', 'x']), max_size=4))
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(-2 * VALUE_LIMIT, 2 * VALUE_LIMIT),
                    st.integers(-10**400, 10**400))


@FAST
@given(names=NAMES, values=st.lists(NUMBERS, max_size=4))
def test_joint_positions_accepts_exactly_the_good_messages(names, values):
    names = list(names)
    result = joint_positions(names, values)
    problem = joint_problem(names, values)
    assert (result is None) == bool(problem), (result, problem)
    if result is not None:
        assert len(result) == 3 and all(math.isfinite(v) and abs(v) <= VALUE_LIMIT
                                        for v in result)
        for name, value in zip(names, values):
            assert result[JOINT_NAMES.index(name)] == value


@FAST
@given(stamps=st.lists(st.integers(-10**12, 10**12), max_size=40),
       now=st.integers(-10**12, 10**12), tolerance=st.integers(0, 10**9))
def test_stamp_gate_accepts_a_non_decreasing_sequence_never_too_far_ahead(
        stamps, now, tolerance):
    gate = StampGate(tolerance, lambda: now)
    accepted = []
    for stamp in stamps:
        previous = gate.last_ns
        reason = gate.check(stamp)
        if reason:
            assert reason in ('out_of_order', 'future')
            assert gate.last_ns == previous
        else:
            assert stamp <= max(now, previous if previous is not None else now) + tolerance
            accepted.append(stamp)
    assert accepted == sorted(accepted)


def _controllers():
    plant = MotorPlant(22.515, 0.0056409, 632.0)
    design = design_resonant(plant, 0.056409, 1.297)
    found = {}
    for method in METHODS:
        discrete = discretize(design, 1e-3, method)
        for mode in ANTI_WINDUP_MODES:
            found[method, mode] = DiscreteController(discrete, 24.0, mode)
    return found


CONTROLLERS = _controllers()
ERRORS = st.floats(-MAX_ERROR, MAX_ERROR, allow_nan=False, allow_infinity=False)


@settings(max_examples=45, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(sorted(CONTROLLERS)),
       errors=st.lists(st.one_of(ERRORS, st.floats(-1.0, 1.0), st.just(0.0)), min_size=1,
                       max_size=300))
def test_discrete_controller_output_is_finite_and_saturated_for_finite_errors(key, errors):
    controller = copy.copy(CONTROLLERS[key])
    controller.reset()
    for error in errors:
        u = controller.step(error)
        assert math.isfinite(u) and abs(u) <= 24.0
        assert all(math.isfinite(x) for x in controller.state())


@FAST
@given(error=st.one_of(st.just(math.nan), st.just(math.inf), st.just(-math.inf),
                       st.floats(min_value=MAX_ERROR, exclude_min=True),
                       st.floats(max_value=-MAX_ERROR, exclude_max=True),
                       st.text(alphabet='xyz', max_size=3), st.none()))
def test_step_checked_rejects_errors_out_of_the_documented_range(error):
    controller = CONTROLLERS['tustin_prewarp', 'back_calculation']
    assume(not isinstance(error, float) or not math.isfinite(error) or abs(error) > MAX_ERROR)
    state = controller.state()
    with pytest.raises(ValueError, match='error must be'):
        controller.step_checked(error)
    assert controller.state() == state


def _bank(lam=0.056409, omega0=1.297, method='tustin_prewarp'):
    return ControllerBank(BankSettings(
        tuple(JointTuning(MotorPlant(22.515, 0.0056409, gear), lam, 24.0)
              for gear in (185.0, 632.0, 140.0)),
        omega0, 1e-3, method, 'back_calculation'))


BANKS = {'lambda': _bank(0.03), 'omega0': _bank(omega0=1.35), 'method': _bank(method='zoh')}
BASE = _bank()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(change=st.sampled_from(sorted(BANKS)),
       history=st.lists(st.tuples(st.floats(-0.01, 0.01), st.floats(-0.01, 0.01),
                                  st.floats(-0.01, 0.01)), min_size=1, max_size=50),
       last=st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)))
def test_retuned_bank_continues_with_the_output_of_the_old_one(change, history, last):
    bank = copy.deepcopy(BASE)
    bank.reset()
    for errors in history:
        bank.update(errors, (0.0, 0.0, 0.0))
    old = copy.deepcopy(bank)
    new = bank.retuned(BANKS[change].settings)
    expected = old.update(last, (0.0, 0.0, 0.0))
    got = new.update(last, (0.0, 0.0, 0.0))
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert 'update' not in vars(new), 'the handover removes itself after one cycle'


@FAST
@given(data=st.dictionaries(st.sampled_from(['/**', 'controller', 'ik', 'motor_sim', 'nobody']),
                            st.fixed_dictionaries({'ros__parameters': st.dictionaries(
                                st.sampled_from(['omega0', 'mode', 'ts', 'joint1.lambda',
                                                 'arm.elbow', 'typo']), ANY, max_size=3)}),
                            max_size=3))
def test_check_sections_raises_only_config_errors(data):
    try:
        check_sections(data, 'fuzz')
    except ConfigError as error:
        assert str(error).startswith('fuzz: ')


ARM = ArmGeometry()


@FAST
@given(point=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.6, 1.2)),
       elbow=st.sampled_from(['up', 'down']))
def test_inverse_kinematics_reaches_the_point_or_raises_unreachable(point, elbow):
    try:
        q = ARM.inverse(point, elbow=elbow)
    except UnreachableError as error:
        assert 'point (' in str(error)
        return
    assert ARM.within_limits(q)
    assert ARM.forward(q) == pytest.approx(point, abs=1e-9)
