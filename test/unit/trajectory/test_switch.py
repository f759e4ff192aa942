"""Tests of the run-time switch between trajectories (trajectory/switch.py)."""

import math

import numpy as np
import pytest
from resonant_ctrl.trajectory import (
    Circle, ConstantSpeed, CosineSpeed, Ellipse, Lemniscate, Lissajous12, PathTrajectory,
    RoundedRectangle)
from resonant_ctrl.trajectory.switch import (
    blend_entry_time, DEFAULT_BLEND_PERIODS, nearest_entry_time, sample_motion, Shifted,
    smoothstep5, smoothstep5_many, SwitchedTrajectory, Trajectory)

CENTER = (0.0, 0.5, 0.2)
ELLIPSE = Ellipse(center=CENTER)
LEMNISCATE = PathTrajectory(Lemniscate(a=0.2, center=CENTER), ConstantSpeed(0.2))
CIRCLE = PathTrajectory(Circle(radius=0.1, center=CENTER), ConstantSpeed(0.2))
RECTANGLE = PathTrajectory(RoundedRectangle(length=0.3, width=0.2, corner_radius=0.05,
                                            center=CENTER), ConstantSpeed(0.15))
LISSAJOUS = PathTrajectory(Lissajous12(a=0.2, b=0.1, center=CENTER, normal=(0.0, 0.3, 1.0)),
                           CosineSpeed(0.2, 0.3, 2))
TS = 1e-3

#: (label, old, new, switch time): the library's paths, several points of the old loop.
CASES = [
    ('ellipse-lemniscate', ELLIPSE, LEMNISCATE, 1.3 * ELLIPSE.period),
    ('ellipse-lemniscate-tip', ELLIPSE, LEMNISCATE, 2.0 * ELLIPSE.period),
    ('ellipse-circle', ELLIPSE, CIRCLE, 1.1 * ELLIPSE.period),
    ('ellipse-circle-side', ELLIPSE, CIRCLE, 1.75 * ELLIPSE.period),
    ('lemniscate-ellipse', LEMNISCATE, ELLIPSE, 1.6 * LEMNISCATE.period),
    ('circle-rectangle', CIRCLE, RECTANGLE, 1.4 * CIRCLE.period),
    ('ellipse-tilted-lissajous', ELLIPSE, LISSAJOUS, 1.2 * ELLIPSE.period),
    ('ellipse-faster', ELLIPSE, Ellipse(center=CENTER, speed=0.3), 1.5 * ELLIPSE.period),
]


def ids(case):
    """Readable test ids."""
    return case[0]


@pytest.fixture(scope='module', params=CASES, ids=ids)
def switched(request):
    """Build the switch of one case, default blend and entry."""
    _, old, new, t_s = request.param
    return SwitchedTrajectory(old, new, t_s)


def five_point(values: np.ndarray, step: float) -> np.ndarray:
    """Five-point central difference along axis 0 (drops two samples at each end)."""
    return (-values[4:] + 8.0 * values[3:-1] - 8.0 * values[1:-3] + values[:-4]) / (12.0 * step)


def test_smoothstep_and_its_derivatives():
    """Derivatives against differences; flat ends; the scalar and array forms agree."""
    x = np.linspace(-0.1, 1.1, 1201)
    w, w1, w2 = smoothstep5_many(x)
    step = x[1] - x[0]
    # Stencils wholly inside (0, 1): the second derivative has a kink at the ends.
    inside = (x[2:-2] > 2.5 * step) & (x[2:-2] < 1.0 - 2.5 * step)
    np.testing.assert_allclose(five_point(w, step)[inside], w1[2:-2][inside], atol=1e-10)
    np.testing.assert_allclose(five_point(w1, step)[inside], w2[2:-2][inside], atol=1e-9)
    for value in x:
        assert smoothstep5(float(value)) == pytest.approx(
            tuple(float(a) for a in smoothstep5_many(np.array(value))), abs=1e-15)
    assert smoothstep5(0.0) == (0.0, 0.0, 0.0)
    assert smoothstep5(1.0) == (1.0, 0.0, 0.0)
    assert smoothstep5(0.5)[0] == 0.5
    assert np.all(np.diff(w) >= 0.0) and w.min() == 0.0 and w.max() == 1.0
    assert w1.max() == pytest.approx(15.0 / 8.0)
    assert np.abs(w2).max() == pytest.approx(10.0 / math.sqrt(3.0), rel=1e-4)


def test_outside_the_blend_it_is_the_old_then_the_new_trajectory(switched):
    """Exactly old before t_s, exactly new at entry_time + (t - t_s) from t_s + T_b."""
    old, new = switched.old, switched.new
    t_s, end = switched.switch_time, switched.blend_end
    assert switched.period == new.period and switched.omega0 == new.omega0
    assert switched.blend_duration == pytest.approx(DEFAULT_BLEND_PERIODS * new.period)
    assert 0.0 <= switched.entry_time < new.period
    for t in (0.0, 0.5 * t_s, t_s - TS, math.nextafter(t_s, -math.inf)):
        assert switched.state(t) == old.state(t)
    for t in (end, end + 0.37, end + 3.0 * new.period):
        expected = new.state(switched.entry_time + t - t_s)
        got = switched.state(t)
        assert got.time == t
        for field in ('position', 'velocity', 'acceleration'):
            np.testing.assert_allclose(getattr(got, field), getattr(expected, field),
                                       rtol=0, atol=1e-12)


def test_position_velocity_and_acceleration_continuous_at_both_ends(switched):
    """At t_s and t_s + T_b the differences vanish as dt^3, dt^2, dt (C^2), analytically."""
    old, settled = switched.old, switched.settled
    for edge, reference, sign in ((switched.switch_time, old, 1.0),
                                  (switched.blend_end, settled, -1.0)):
        gaps = []
        for delta in (1e-3, 1e-4):
            t = edge + sign * delta
            got, ref = switched.state(t), reference.state(t)
            gaps.append([math.dist(getattr(got, f), getattr(ref, f))
                         for f in ('position', 'velocity', 'acceleration')])
        (p1, v1, a1), (p2, v2, a2) = gaps
        # Orders 3, 2, 1: a tenth of the step leaves 1e-3, 1e-2, 1e-1 of the difference.
        assert p2 <= 1.1e-3 * p1 + 1e-15
        assert v2 <= 1.1e-2 * v1 + 1e-14
        assert a2 <= 1.1e-1 * a1 + 1e-12
        # And they are small at the 1 ms sampling: bounded by the smoothstep's Taylor terms.
        gap = switched.gap() + 1.0   # |d| <= gap + 1 m: a generous bound of the blend's gap
        assert p1 <= 10.0 * (1e-3 / switched.blend_duration) ** 3 * gap
        assert a1 <= 70.0 * 1e-3 / switched.blend_duration ** 3 * gap + 1e-2


def test_no_jump_at_the_1ms_sampling_across_the_ends(switched):
    """Per-sample differences across each end: velocity and acceleration match them."""
    for edge in (switched.switch_time, switched.blend_end):
        t = edge + TS * np.arange(-12, 13)
        states = [switched.state(float(time)) for time in t]
        position = np.array([s.position for s in states])
        velocity = np.array([s.velocity for s in states])
        acceleration = np.array([s.acceleration for s in states])
        # C^2 with a jerk step at the ends: differences keep 1e-6 m/s and 2e-3 m/s^2.
        np.testing.assert_allclose(five_point(position, TS), velocity[2:-2], rtol=0, atol=1e-6)
        np.testing.assert_allclose(five_point(velocity, TS), acceleration[2:-2], rtol=0,
                                   atol=2e-3)
        # No step above the sampling: each per-sample change is the motion's over 1 ms.
        step = np.linalg.norm(np.diff(position, axis=0), axis=1)
        speed = np.linalg.norm(velocity, axis=1)
        assert np.all(step <= TS * np.maximum(speed[1:], speed[:-1])
                      + 0.5 * TS ** 2 * np.linalg.norm(acceleration, axis=1).max() * 1.01)


def test_blend_states_are_the_derivatives_of_the_blended_position(switched):
    """Inside the blend: velocity and acceleration against five-point differences at 1 ms."""
    t = np.linspace(switched.switch_time + 0.01, switched.blend_end - 0.01, 7)
    for centre in t:
        times = centre + TS * np.arange(-2, 3)
        motion = sample_motion(switched, times)
        np.testing.assert_allclose(five_point(motion.position, TS)[0], motion.velocity[2],
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(five_point(motion.velocity, TS)[0], motion.acceleration[2],
                                   rtol=0, atol=1e-6)


def test_scalar_states_and_samples_agree_and_warm_starts_change_nothing(switched):
    """state(t, previous) over a run through the blend equals state(t) and sample(t)."""
    count = int((switched.blend_duration + 0.4) / 0.01)
    t = switched.switch_time - 0.2 + 0.01 * np.arange(count)
    motion = switched.sample(t)
    previous = None
    for index, time in enumerate(t):
        warm = switched.state(float(time), previous)
        cold = switched.state(float(time))
        previous = warm
        for field, values in (('position', motion.position), ('velocity', motion.velocity),
                              ('acceleration', motion.acceleration)):
            np.testing.assert_allclose(getattr(warm, field), getattr(cold, field), rtol=0,
                                       atol=1e-12)
            np.testing.assert_allclose(getattr(warm, field), values[index], rtol=0,
                                       atol=1e-12)
    # A state it did not return is not used as a warm start.
    foreign = ELLIPSE.state(0.0)
    t_mid = 0.5 * (switched.switch_time + switched.blend_end)
    assert switched.state(t_mid, foreign) == switched.state(t_mid)


def test_tip_speed_is_bounded_over_the_blend(switched):
    """|v| <= max(|v_old|, |v_new|) + 15/8 max|d| / T_b; and within 1.5x the paths' speeds."""
    t = np.linspace(switched.switch_time, switched.blend_end, 2001)
    blend = sample_motion(switched, t)
    old = sample_motion(switched.old, t)
    new = sample_motion(switched.settled, t)
    gap = np.linalg.norm(new.position - old.position, axis=1).max()
    speed = np.linalg.norm(blend.velocity, axis=1)
    paths = np.maximum(np.linalg.norm(old.velocity, axis=1), np.linalg.norm(new.velocity, axis=1))
    assert np.all(speed <= paths + 15.0 / 8.0 * gap / switched.blend_duration + 1e-12)
    grid = np.linspace(0.0, 2.0 * max(switched.old.period, switched.new.period), 4001)
    fastest = max(np.linalg.norm(sample_motion(path, grid).velocity, axis=1).max()
                  for path in (switched.old, switched.new))
    assert speed.max() <= 1.5 * fastest


@pytest.mark.parametrize('case', CASES[:4], ids=ids)
def test_entry_times(case):
    """'nearest' is the nearest point; 'blend' the smallest mean squared gap; a number is kept."""
    _, old, new, t_s = case
    here = np.asarray(old.state(t_s).position)
    dense = np.linspace(0.0, new.period, 200_001)
    distance = np.linalg.norm(sample_motion(new, dense).position - here, axis=1)
    nearest = nearest_entry_time(old, new, t_s)
    assert math.dist(new.state(nearest).position, here) <= distance.min() + 1e-12
    duration = DEFAULT_BLEND_PERIODS * new.period
    u = np.linspace(0.0, duration, 65)
    p_old = sample_motion(old, t_s + u).position

    def cost(tau):
        return np.mean(np.sum((sample_motion(new, tau + u).position - p_old) ** 2, axis=1))

    best = blend_entry_time(old, new, t_s, duration)
    # cost(tau) on a grid of 1001 entry times, all sampled at once.
    taus = np.linspace(0.0, new.period, 1001)
    grid = sample_motion(new, taus[:, None] + u).position
    coarse = np.mean(np.sum((grid - p_old) ** 2, axis=2), axis=1).min()
    assert cost(best) <= coarse * (1 + 1e-6) + 1e-12
    assert cost(best) <= cost(nearest) * (1 + 1e-6) + 1e-12
    assert SwitchedTrajectory(old, new, t_s, entry='nearest').entry_time == nearest
    explicit = SwitchedTrajectory(old, new, t_s, 1.0, entry=new.period + 0.25)
    assert explicit.entry_time == pytest.approx(0.25)
    assert explicit.blend_duration == 1.0


def test_paths_that_meet_start_the_blend_without_a_gap():
    """At a point the two paths share the nearest entry has no gap (only velocity turns)."""
    switched = SwitchedTrajectory(ELLIPSE, LEMNISCATE, 2.0 * ELLIPSE.period, entry='nearest')
    assert switched.gap() < 1e-9   # both start at the +a tip: (0.2, 0) from the centre
    faster = SwitchedTrajectory(ELLIPSE, Ellipse(center=CENTER, speed=0.3), 7.0, 2.0,
                                entry='nearest')
    assert faster.gap() < 1e-9


def test_switching_again_after_the_blend_forgets_the_first_path():
    """A second switch after the first has settled starts from its new path (no nesting)."""
    first = SwitchedTrajectory(ELLIPSE, CIRCLE, 6.0)
    second = SwitchedTrajectory(first, LEMNISCATE, first.blend_end + 1.0)
    assert isinstance(second.old, Shifted) and second.old.base is CIRCLE
    t = second.switch_time - 0.5
    assert second.state(t).position == pytest.approx(first.state(t).position, abs=1e-12)
    # A switch during a blend blends from the blend, still continuously.
    during = SwitchedTrajectory(first, LEMNISCATE, 0.5 * (first.switch_time + first.blend_end))
    assert during.old is first
    edge = during.switch_time
    for delta, tolerance in ((1e-4, 1e-10), (1e-5, 1e-13)):
        assert math.dist(during.state(edge + delta).position,
                         first.state(edge + delta).position) < tolerance
    assert isinstance(during, Trajectory) and isinstance(Shifted(CIRCLE, 1.0), Trajectory)


def test_invalid_arguments_are_refused_naming_what_is_allowed():
    """Each bad argument names itself and what it may be."""
    with pytest.raises(ValueError, match='blend_duration must be > 0 s'):
        SwitchedTrajectory(ELLIPSE, CIRCLE, 1.0, 0.0)
    with pytest.raises(ValueError, match='blend_duration'):
        SwitchedTrajectory(ELLIPSE, CIRCLE, 1.0, math.nan)
    with pytest.raises(ValueError, match='switch_time'):
        SwitchedTrajectory(ELLIPSE, CIRCLE, math.inf)
    with pytest.raises(ValueError, match='entry must be one of blend, nearest or an entry time'):
        SwitchedTrajectory(ELLIPSE, CIRCLE, 1.0, entry='closest')
    with pytest.raises(ValueError, match='entry'):
        SwitchedTrajectory(ELLIPSE, CIRCLE, 1.0, entry=math.nan)
    with pytest.raises(ValueError, match='new must be a trajectory'):
        SwitchedTrajectory(ELLIPSE, Circle(), 1.0)
    with pytest.raises(ValueError, match='offset'):
        Shifted(CIRCLE, math.inf)
