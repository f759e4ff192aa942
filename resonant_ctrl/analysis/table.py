"""
Per-loop tracking figures of a recorded run: the paper's Table 1 and more.

The actual tip is the forward kinematics of ``/joint_states`` with the arm the run was recorded
with (its ``run_config`` metadata), at every state; ``/tip/actual`` (which the ik node publishes
decimated, for display) is used when the bag has no run configuration. The reference and actual
tip positions are paired by header stamp (sim time), the run is cut into loops of one
trajectory period starting at the first paired stamp, and each loop gets the maximum and RMS
Cartesian tip error, the per-joint maximum error between ``/joint_setpoints`` and
``/joint_states`` (paired by stamp, joints by name) and the peak motor voltage.

Path segments: the loops are cut by the period in force. Each ``/trajectory/omega0`` message
(std_msgs/Float64, latched, no header) starts a segment, and the contract with the trajectory
node is that it publishes the new ω0 immediately before the first reference of the new
segment. So a segment starts at the header stamp of the first ``/tip/reference`` message
whose publish time is at or after the ω0 message's publish time: both publish times are the
writer's source timestamps, taken by the one trajectory process on one clock, so this holds in
lockstep (stamps on sim time, publish times on the wall clock) and in realtime alike. The
segment whose start is at or before the first paired stamp (the last such ω0) is segment 1,
from that stamp; a ω0 published after the last reference starts none; of ω0 messages that
would start segments at the same stamp the last published wins. Loop 1 of each later segment
begins at its start (the switch), so it holds the switch transient; the last loop before a
change ends there, marked partial. With one ω0 (or ``--period``) there is one segment: the
table of a run without a switch.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math
import os
from pathlib import Path
from typing import Any, Sequence
import warnings

import numpy as np

from resonant_ctrl import paper
from resonant_ctrl.bag.reader import BagReader, MissingTopicsError, Progress, Series, TopicInfo
from resonant_ctrl.config.record import recorded_arm, RUN_CONFIG_RECORD
from resonant_ctrl.omega0 import omega0_from_period, period_from_omega0
from resonant_ctrl.params import GRAPH_ABSOLUTE_TOPICS, graph_topic

#: Table 1 of the paper, maximum tip error per loop [mm]: loop 1, then loops 2, 3, 4, 5 ...
PAPER_TABLE1_MM = paper.TABLE1_MM


def paper_max_error_mm(loop: int) -> float:
    """
    Return the paper's maximum tip error of a loop (Table 1).

    Parameters
    ----------
    loop
        Loop number, 1-based.

    Returns
    -------
    float
        0.5408 mm for loop 1, 0.013606 mm for every later loop.

    """
    return PAPER_TABLE1_MM[0] if loop <= 1 else PAPER_TABLE1_MM[1]


@dataclass(frozen=True)
class TopicNames:
    """Topic names of the tracking graph (the defaults are the launch file's)."""

    reference: str = '/tip/reference'
    actual: str = '/tip/actual'
    setpoints: str = '/joint_setpoints'
    states: str = '/joint_states'
    commands: str = '/motor_commands'
    diagnostics: str = '/diagnostics'
    clock: str = '/clock'
    omega0: str = '/trajectory/omega0'
    load_torque: str = '/motor_sim/load_torque'
    design: str = '/controller/design'

    @classmethod
    def in_namespace(cls, namespace: str) -> TopicNames:
        """Return the names of a graph run under ``namespace`` (``/arm1/joint_states``)."""
        return cls(**{key: graph_topic(value.lstrip('/') if value not in GRAPH_ABSOLUTE_TOPICS
                                       else value, namespace)
                      for key, value in asdict(cls()).items()})

    def required(self) -> tuple[str, ...]:
        """Return the topics without which there is no Table 1 (and one of :meth:`actual_tip`)."""
        return (self.reference,)

    def actual_tip(self) -> tuple[str, ...]:
        """Return the topics that give the actual tip, preferred first."""
        return self.states, self.actual

    def topics(self) -> tuple[str, ...]:
        """Return every topic the analysis reads."""
        return tuple(asdict(self).values())


@dataclass
class RunData:
    """The arrays of one recorded run, as read from its bag."""

    path: Path
    names: TopicNames
    series: dict[str, Series]
    topics: dict[str, TopicInfo]
    truncated: bool = False
    warnings: list[str] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    def get(self, topic: str) -> Series | None:
        """Return a topic's series, or ``None`` when it is absent or empty."""
        series = self.series.get(topic)
        return series if series is not None and len(series) else None


def load_run(path: str | os.PathLike, names: TopicNames | None = None,
             progress: Progress | None = None) -> RunData:
    """
    Read the topics of a tracking run from a bag.

    Parameters
    ----------
    path
        Bag directory or ``.mcap`` file.
    names
        Topic names; by default those of the graph in the namespace the recorder ran in
        (its ``run_config`` record's ``namespace``, else the root).
    progress
        ``progress(done, total)`` while reading.

    Returns
    -------
    RunData
        The arrays.

    Raises
    ------
    resonant_ctrl.bag.reader.BagReadError
        If the path is not a bag.
    MissingTopicsError
        If the tip reference is missing, or both the joint states and the actual tip are.

    """
    reader = BagReader(path)
    metadata = reader.metadata_records()
    if names is None:
        names = TopicNames.in_namespace(
            metadata.get(RUN_CONFIG_RECORD, {}).get('namespace', '/'))
    reader.require(*names.required())
    if not any(topic in reader.topics for topic in names.actual_tip()):
        raise MissingTopicsError(reader.path, names.actual_tip(), reader.topics)
    series = reader.series(names.topics(), progress=progress)
    return RunData(path=Path(path), names=names, series=series, topics=dict(reader.topics),
                   truncated=reader.truncated, warnings=list(reader.warnings),
                   metadata=metadata)


def trajectory_period(run: RunData, override_s: float | None = None) -> tuple[float, str]:
    """
    Return the trajectory period and where it came from.

    Parameters
    ----------
    run
        The run.
    override_s
        A period given by the user [s]; wins over the bag.

    Returns
    -------
    tuple[float, str]
        Period [s] and its source (``'--period'`` or the ω0 topic).

    Raises
    ------
    ValueError
        If there is no override and no usable ω0 in the bag.

    """
    if override_s is not None:
        if not (override_s > 0 and math.isfinite(override_s)):
            raise ValueError(f'the period must be a positive number of seconds, got {override_s}')
        return float(override_s), '--period'
    series = run.get(run.names.omega0)
    if series is None or 'data' not in series.values:
        raise ValueError(f'bag {run.path} has no {run.names.omega0} (std_msgs/Float64 ω0 in '
                         'rad/s); pass the trajectory period with --period')
    omega0 = float(series.values['data'][-1])
    if not (omega0 > 0 and math.isfinite(omega0)):
        raise ValueError(f'{run.names.omega0} holds ω0 = {omega0}, not a positive frequency; '
                         'pass the trajectory period with --period')
    return period_from_omega0(omega0), run.names.omega0


@dataclass(frozen=True)
class SegmentStart:
    """Where a path segment starts: a reference stamp and the ω0 in force from it."""

    start_ns: int
    """Header stamp of the segment's first ``/tip/reference`` [ns]."""
    omega0_rad_s: float
    """The segment's ω0 [rad/s]."""
    publish_ns: int | None = None
    """Publish time of the ω0 message [ns] (None: a period given by the user)."""


def omega0_segments(run: RunData, t0_ns: int) -> list[SegmentStart]:
    """
    Return the path segments of a run from its ``/trajectory/omega0`` messages.

    See the module docstring for the contract. The first segment starts at ``t0_ns`` (the
    first paired stamp) with the ω0 in force there; when no ω0 was published before the first
    reference, the first one counts from the start (with a warning in ``run.warnings``).

    Parameters
    ----------
    run
        The run.
    t0_ns
        The first paired tip stamp [ns] (:attr:`Aligned.t0_ns`).

    Returns
    -------
    list[SegmentStart]
        At least one segment, by increasing start stamp.

    Raises
    ------
    ValueError
        If the bag has no ω0, or none that is positive and finite (the others are skipped,
        with a warning in ``run.warnings``).

    """
    names = run.names
    series = run.get(names.omega0)
    if series is None or 'data' not in series.values:
        raise ValueError(f'bag {run.path} has no {names.omega0} (std_msgs/Float64 ω0 in '
                         'rad/s); pass the trajectory period with --period')
    ref = run.get(names.reference)
    assert ref is not None and ref.stamp_ns is not None, 'align() checked the reference'
    order = np.argsort(ref.publish_ns, kind='stable')
    published, stamps = ref.publish_ns[order], ref.stamp_ns[order]
    starts: dict[int, SegmentStart] = {}
    initial: SegmentStart | None = None
    valid = 0
    for index in np.argsort(series.publish_ns, kind='stable'):
        publish = int(series.publish_ns[index])
        omega0 = float(series.values['data'][index])
        if not (omega0 > 0 and math.isfinite(omega0)):
            run.warnings.append(f'{names.omega0}: ω0 = {omega0} (published at {publish} ns) '
                                'is not a positive frequency: ignored')
            continue
        valid += 1
        at = int(np.searchsorted(published, publish, side='left'))
        if at == len(published):
            continue   # after the last reference: starts no segment
        segment = SegmentStart(int(stamps[at]), omega0, publish)
        if segment.start_ns <= t0_ns:
            initial = segment
        else:
            starts[segment.start_ns] = segment
    if initial is None and not starts:   # every ω0 came after the last reference
        data = series.values['data']
        ok = np.flatnonzero((data > 0) & np.isfinite(data))
        if not valid or not len(ok):
            raise ValueError(f'{names.omega0} holds no positive ω0; pass the trajectory '
                             'period with --period')
        index = ok[np.argmax(series.publish_ns[ok])]
        return [SegmentStart(t0_ns, float(data[index]), int(series.publish_ns[index]))]
    if initial is None:   # the earliest segment's ω0 counts from the start
        initial = starts.pop(min(starts))
        run.warnings.append(f'{names.omega0}: no ω0 before the first reference; the first '
                            f'(ω0 = {initial.omega0_rad_s:.6g} rad/s) applies from the start')
    later = [starts[key] for key in sorted(starts)]
    return [SegmentStart(t0_ns, initial.omega0_rad_s, initial.publish_ns)] + later


def _unique_by_stamp(series: Series) -> tuple[np.ndarray, np.ndarray]:
    """Return sorted unique stamps and the index of each one's first message."""
    assert series.stamp_ns is not None, f'{series.topic}: the callers pass stamped series only'
    stamps, index = np.unique(series.stamp_ns, return_index=True)
    return stamps, index


def _pair(a: Series, b: Series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return common stamps and the message indices into ``a`` and ``b``."""
    sa, ia = _unique_by_stamp(a)
    sb, ib = _unique_by_stamp(b)
    common, ka, kb = np.intersect1d(sa, sb, assume_unique=True, return_indices=True)
    return common, ia[ka], ib[kb]


def _sampled_at(a: Series, key: str, b: Series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Pair ``a`` with ``b`` by stamp, or interpolate ``a`` at ``b``'s stamps.

    In lockstep runs the stamps match exactly. In realtime runs the reference is stamped by its
    own timer, so it is interpolated (cubic spline, per coordinate) at the stamps of ``b``
    inside its time range. Returns the stamps, ``a``'s values at them and the indices into ``b``.
    """
    common, ia, ib = _pair(a, b)
    sb, jb = _unique_by_stamp(b)
    if len(common) >= 0.5 * len(sb):
        return common, a.values[key][ia], ib
    from scipy.interpolate import CubicSpline
    sa, ja = _unique_by_stamp(a)
    inside = (sb >= sa[0]) & (sb <= sa[-1])
    if len(sa) < 4 or not np.any(inside):
        return common, a.values[key][ia], ib
    values = a.values[key][ja]
    spline = CubicSpline((sa - sa[0]) * 1e-9, values, axis=0)
    return sb[inside], spline((sb[inside] - sa[0]) * 1e-9), jb[inside]


def _column_order(reference: tuple[str, ...], other: tuple[str, ...], width: int) -> list[int]:
    """Return the columns of ``other`` in the joint order of ``reference`` (by name if both)."""
    if reference and other and set(reference[:width]) <= set(other):
        return [other.index(name) for name in reference[:width]]
    return list(range(width))


@dataclass
class Aligned:
    """
    A run's signals paired by stamp, times relative to the first paired tip stamp.

    Attributes
    ----------
    t0_ns
        The first paired tip stamp [ns]: loop 1 starts here.
    tip_t
        Paired tip stamps [s].
    tip_reference, tip_actual
        Tip positions [m], (N, 3).
    tip_error
        ``|actual - reference|`` [m].
    joint_names
        Joint order of the joint arrays.
    joint_t, joint_error
        Paired joint stamps [s] and ``state - setpoint`` [rad], (M, J).
    command_t, voltage
        ``/motor_commands`` stamps [s] and efforts (motor voltages) [V], (K, J).
    load_t, load_torque
        ``motor_sim/load_torque`` stamps [s] and efforts (the load torque on each motor shaft)
        [N m], (L, J); empty without that topic (the ``mujoco`` backend publishes it).

    """

    t0_ns: int
    tip_t: np.ndarray
    tip_reference: np.ndarray
    tip_actual: np.ndarray
    tip_error: np.ndarray
    joint_names: tuple[str, ...] = ()
    joint_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_error: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    command_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    voltage: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    load_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load_torque: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    unpaired_reference: int = 0
    unpaired_actual: int = 0
    actual_source: str = ''


def actual_tip(run: RunData) -> tuple[Series, str]:
    """
    Return the run's actual tip positions and where they come from.

    The forward kinematics of ``/joint_states`` (joints by name) with the recorded arm; the
    default arm when the bag has joint states but no ``run_config`` and no ``/tip/actual``
    (with a warning in ``run.warnings``); else ``/tip/actual``.

    Parameters
    ----------
    run
        The run.

    Returns
    -------
    tuple[Series, str]
        A PointStamped-like series (``values['point']``, ``stamp_ns``) and its source.

    Raises
    ------
    ValueError
        If neither source has stamped messages.

    """
    names = run.names
    states, tips = run.get(names.states), run.get(names.actual)
    arm = None
    if states is not None and states.stamp_ns is not None and 'position' in states.values:
        record = run.metadata.get(RUN_CONFIG_RECORD)
        try:
            arm = recorded_arm(record) if record else None
        except ValueError as error:
            run.warnings.append(f'the recorded run configuration gives no arm ({error})')
        if arm is None and tips is None:
            from resonant_ctrl.config.factories import arm_from
            from resonant_ctrl.params import IK
            arm = arm_from({spec.name: spec.default for spec in IK})
            run.warnings.append(f'bag {run.path} has no run configuration: the actual tip is '
                                f'the forward kinematics of {names.states} with the default arm')
    if arm is not None and states is not None:  # an arm only with states
        q = states.values['position']
        order = _column_order(('joint1', 'joint2', 'joint3'), states.names, 3)
        points = arm.forward_many(q[:, order])
        series = Series(topic=names.states, type_name='geometry_msgs/msg/PointStamped',
                        log_ns=states.log_ns, publish_ns=states.publish_ns,
                        stamp_ns=states.stamp_ns, values={'point': points})
        return series, f'forward kinematics of {names.states}'
    if tips is None or tips.stamp_ns is None:
        raise ValueError(f'bag {run.path}: neither {names.states} nor {names.actual} has '
                         'stamped messages')
    return tips, names.actual


def align(run: RunData) -> Aligned:
    """
    Pair the run's reference/actual tips and setpoints/states by stamp.

    Parameters
    ----------
    run
        The run.

    Returns
    -------
    Aligned
        The paired arrays.

    Raises
    ------
    ValueError
        If the tip topics have no stamps in common.

    """
    names = run.names
    ref = run.get(names.reference)
    if ref is None or ref.stamp_ns is None:
        raise ValueError(f'bag {run.path}: {names.reference} must be a non-empty '
                         'geometry_msgs/PointStamped topic')
    act, source = actual_tip(run)
    assert act.stamp_ns is not None, 'actual_tip returns a stamped series only'
    stamps, p_ref, ia = _sampled_at(ref, 'point', act)
    if not len(stamps):
        raise ValueError(f'bag {run.path}: no stamp of {names.reference} matches one of '
                         f'{source}')
    t0 = int(stamps[0])
    p_act = act.values['point'][ia]
    out = Aligned(
        t0_ns=t0, tip_t=(stamps - t0) * 1e-9, tip_reference=p_ref, tip_actual=p_act,
        tip_error=np.linalg.norm(p_act - p_ref, axis=1),
        unpaired_reference=max(0, len(np.unique(ref.stamp_ns)) - len(stamps)),
        unpaired_actual=max(0, len(np.unique(act.stamp_ns)) - len(stamps)),
        actual_source=source)

    sp, st = run.get(names.setpoints), run.get(names.states)
    if (sp is not None and st is not None and sp.stamp_ns is not None
            and st.stamp_ns is not None):
        common, q_sp, i_st = _sampled_at(sp, 'position', st)
        q_st = st.values['position'][i_st]
        width = min(q_sp.shape[1], q_st.shape[1])
        order = _column_order(sp.names, st.names, width)
        out.joint_names = sp.names[:width] or st.names[:width]
        out.joint_t = (common - t0) * 1e-9
        out.joint_error = q_st[:, order] - q_sp[:, :width]

    cmd = run.get(names.commands)
    if cmd is not None and cmd.stamp_ns is not None:
        stamps, index = _unique_by_stamp(cmd)
        effort = cmd.values['effort'][index]
        width = out.joint_error.shape[1] if out.joint_names else effort.shape[1]
        order = _column_order(out.joint_names, cmd.names, min(width, effort.shape[1]))
        out.command_t = (stamps - t0) * 1e-9
        out.voltage = effort[:, order]

    load = run.get(names.load_torque)
    if load is not None and load.stamp_ns is not None and 'effort' in load.values:
        stamps, index = _unique_by_stamp(load)
        effort = load.values['effort'][index]
        width = out.joint_error.shape[1] if out.joint_names else effort.shape[1]
        order = _column_order(out.joint_names, load.names, min(width, effort.shape[1]))
        out.load_t = (stamps - t0) * 1e-9
        out.load_torque = effort[:, order]
    return out


@dataclass(frozen=True)
class LoopStats:
    """
    Tracking figures of one loop (one trajectory period).

    Attributes
    ----------
    loop
        1-based loop number.
    start_s, end_s
        The loop's window relative to the first paired stamp [s].
    samples
        Paired tip samples in the window.
    complete
        Whether the recording covers the whole window.
    max_error_mm, rms_error_mm
        Maximum and RMS of the Cartesian tip error [mm].
    joint_max_error_rad
        Per joint, maximum ``|state - setpoint|`` [rad]; empty without joint topics, NaN for a
        loop without joint samples.
    peak_voltage_v
        Per joint, maximum ``|motor voltage|`` [V]; empty without ``/motor_commands``.
    paper_max_error_mm
        The paper's Table 1 value for this loop.

    """

    loop: int
    start_s: float
    end_s: float
    samples: int
    complete: bool
    max_error_mm: float
    rms_error_mm: float
    joint_max_error_rad: tuple[float, ...]
    peak_voltage_v: tuple[float, ...]
    paper_max_error_mm: float

    @property
    def peak_voltage_max_v(self) -> float:
        """Return the largest peak voltage over the joints (NaN without commands)."""
        finite = [v for v in self.peak_voltage_v if math.isfinite(v)]
        return max(finite) if finite else math.nan

    @property
    def ratio_to_paper(self) -> float:
        """Return ``max_error_mm / paper_max_error_mm``."""
        return self.max_error_mm / self.paper_max_error_mm


@dataclass(frozen=True)
class PathSegment:
    """
    The loops of one stretch of the run under one ω0 (see the module docstring).

    Attributes
    ----------
    index
        1-based segment number.
    start_ns
        Header stamp of its first reference [ns] (segment 1: the first paired stamp).
    start_s, end_s
        Its window relative to the first paired stamp [s]; ``end_s`` is the next segment's
        start, or the last paired stamp.
    omega0_rad_s, period_s
        Its ω0 and period ``2 pi / omega0``.
    omega0_publish_ns
        Publish time of the ω0 message that started it [ns] (None: ``--period``).
    loops
        Its loops, numbered from 1 (loop 1 of a later segment holds the switch transient).

    """

    index: int
    start_ns: int
    start_s: float
    end_s: float
    omega0_rad_s: float
    period_s: float
    omega0_publish_ns: int | None
    loops: tuple[LoopStats, ...]


@dataclass(frozen=True)
class TrackingTable:
    """
    The per-loop figures of a run beside the paper's Table 1.

    ``loops`` holds the loops of every path segment in time order (each segment numbers its
    own from 1); ``period_s`` is segment 1's. ``segments`` is empty only for a table built by
    hand without them.
    """

    period_s: float
    period_source: str
    t0_ns: int
    duration_s: float
    joint_names: tuple[str, ...]
    loops: tuple[LoopStats, ...]
    unpaired_reference: int = 0
    unpaired_actual: int = 0
    actual_source: str = ''
    segments: tuple[PathSegment, ...] = ()

    @property
    def omega0_rad_s(self) -> float:
        """Return the fundamental frequency 2π / period [rad/s]."""
        return omega0_from_period(self.period_s)

    def to_dict(self) -> dict[str, Any]:
        """Return plain data for JSON (NaN becomes ``None``)."""
        def clean(value: Any) -> Any:
            if isinstance(value, float) and not math.isfinite(value):
                return None
            if isinstance(value, (list, tuple)):
                return [clean(v) for v in value]
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            return value

        data = asdict(self)
        data['omega0_rad_s'] = self.omega0_rad_s
        data['paper_table1_mm'] = {'loop_1': PAPER_TABLE1_MM[0], 'loops_2_on': PAPER_TABLE1_MM[1]}
        return clean(data)


def _window_max(t: np.ndarray, values: np.ndarray, lo: float, hi: float) -> tuple[float, ...]:
    """Return per column the max of ``|values|`` with ``lo <= t < hi`` (NaN if none)."""
    if values.ndim != 2 or not values.shape[1]:
        return ()
    a, b = np.searchsorted(t, [lo, hi], side='left')
    if b <= a:
        return tuple([math.nan] * values.shape[1])
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)  # an all-NaN column gives NaN
        return tuple(float(v) for v in np.nanmax(np.abs(values[a:b]), axis=0))


def tracking_table(aligned: Aligned, period_s: float, period_source: str = '',
                   changes: Sequence[SegmentStart] = ()) -> TrackingTable:
    """
    Split the run into path segments and loops of their period; compute each loop's figures.

    Parameters
    ----------
    aligned
        The paired signals (:func:`align`).
    period_s
        Trajectory period of the first segment [s] (the only one without ``changes``).
    period_source
        Where the period came from, for the report.
    changes
        The segment starts of :func:`omega0_segments`, by increasing stamp: those at or
        before the first paired stamp only give segment 1 its ω0 message's publish time (its
        period is ``period_s``), each later one starts a segment.

    Returns
    -------
    TrackingTable
        One :class:`LoopStats` per loop that has paired tip samples, and the segments.

    """
    t = aligned.tip_t
    last = float(t[-1])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    t0 = aligned.t0_ns
    first = [c for c in changes if c.start_ns <= t0]
    starts = [SegmentStart(t0, omega0_from_period(period_s),
                           first[-1].publish_ns if first else None)]
    starts += [c for c in changes if c.start_ns > t0]
    segments = []
    for index, segment in enumerate(starts):
        start = (segment.start_ns - t0) * 1e-9
        period = period_s if index == 0 else period_from_omega0(segment.omega0_rad_s)
        end = (starts[index + 1].start_ns - t0) * 1e-9 if index + 1 < len(starts) else math.inf
        # As many loops as reach the segment's end (or the last stamp, for the last one).
        span = (last if math.isinf(end) else math.nextafter(end, -math.inf)) - start
        loops = []
        for k in range(int(span // period) + 1):
            lo, hi = start + k * period, start + (k + 1) * period
            cut = hi > end   # the next segment starts inside this loop
            hi = min(hi, end)
            a, b = np.searchsorted(t, [lo, hi], side='left')
            if b <= a:
                continue
            err_mm = aligned.tip_error[a:b] * 1e3
            loops.append(LoopStats(
                loop=k + 1, start_s=lo, end_s=hi, samples=int(b - a),
                complete=not cut and last >= hi - 1.5 * dt,
                max_error_mm=float(err_mm.max()),
                rms_error_mm=float(np.sqrt(np.mean(err_mm ** 2))),
                joint_max_error_rad=_window_max(aligned.joint_t, aligned.joint_error, lo, hi),
                peak_voltage_v=_window_max(aligned.command_t, aligned.voltage, lo, hi),
                paper_max_error_mm=paper_max_error_mm(k + 1)))
        segments.append(PathSegment(
            index=index + 1, start_ns=segment.start_ns, start_s=start, end_s=min(end, last),
            omega0_rad_s=segment.omega0_rad_s, period_s=period,
            omega0_publish_ns=segment.publish_ns, loops=tuple(loops)))
    return TrackingTable(
        period_s=period_s, period_source=period_source, t0_ns=t0, duration_s=last,
        joint_names=aligned.joint_names,
        loops=tuple(loop for segment in segments for loop in segment.loops),
        unpaired_reference=aligned.unpaired_reference, unpaired_actual=aligned.unpaired_actual,
        actual_source=aligned.actual_source, segments=tuple(segments))
