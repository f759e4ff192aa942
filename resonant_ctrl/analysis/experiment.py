"""
An identification record from a bag: each joint's applied voltage and measured position.

The graph's controller answers the joint state stamped ``t_k`` with the command stamped
``t_k``, applied from then until the next sample (lockstep exactly; realtime from its
arrival, a fraction of a sample later). So the record pairs ``/motor_commands`` (effort: the
voltages) with ``/joint_states`` (position) by stamp, on the sample grid. A realtime record
misses samples (skipped by the simulator or a driver, lost by the recorder): a missing state is
interpolated and a missing command held (the amplifier holds the last one) over gaps of up to
:data:`MAX_BRIDGED` samples, and the longest stretch without a longer gap is kept. In a
realtime record each sample's voltage is the mean of what was applied over it, each command
from its send time (:func:`applied_voltages`). Joints are found by the names the recording
carries: the run configuration's ``joint_names`` (a real arm's driver names), else
``joint1..3``. The gear ratios come from the recorded run configuration (the fit's ``K`` is the
motor's, behind them).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from typing import Any, Sequence, TYPE_CHECKING

import numpy as np
from resonant_ctrl.bag.reader import BagReader, MissingTopicsError
from resonant_ctrl.config.record import recorded_run_config, RUN_CONFIG_RECORD
from resonant_ctrl.config.run import RunConfig
from resonant_ctrl.params import GRAPH_NODES, graph_topic, JOINTS

if TYPE_CHECKING:  # the fit (scipy) is imported by what identifies, not by what reads
    from resonant_ctrl.identification.fit import JointIdentification

#: The longest run of missing samples (states or commands) bridged inside a record.
MAX_BRIDGED = 5
#: Settling after an excitation before the soft friction's shape is fitted [s].
SETTLE = 0.2
#: Fewest tracking samples after an excitation for the shape to be fitted there alone.
MIN_TRACKING_SAMPLES = 500
#: The controller's parameter of each identified quantity: the design's model of the motor,
#: which leaves the shared (simulated) jointN.K and jointN.T as they are.
_WRITTEN = {'K': 'design_K', 'T': 'design_T'}

__all__ = ['applied_voltages', 'ExperimentRecord', 'friction_shape_window',
           'identified_document', 'read_record']


@dataclass(frozen=True)
class ExperimentRecord:
    """The samples of one recorded run that an identification fits."""

    time: np.ndarray
    """Sample times from the first [s], shape ``(n,)``."""
    voltages: np.ndarray
    """The command of each sample [V], ``(n, 3)``, joints 1..3."""
    positions: np.ndarray
    """The measured joint positions [rad], ``(n, 3)``."""
    joint_names: tuple[str, ...]
    """The recording's names of joints 1..3."""
    gear_ratios: tuple[float, ...]
    """``jointN.gear_ratio`` of the recorded run."""
    mode: str
    """``lockstep`` or ``realtime``."""
    skipped: int
    """Grid samples left out: outside the longest stretch without a long gap."""
    config: RunConfig | None
    """The recorded run configuration."""
    bridged: int = 0
    """Samples whose state the recording lacks, interpolated (gaps of :data:`MAX_BRIDGED`)."""
    held: int = 0
    """Samples without a command, the last one held (gaps of :data:`MAX_BRIDGED` at most)."""
    delay_s: float = 0.0
    """Median delay from a command's stamp to its arrival [s] (realtime; 0 in lockstep)."""
    resolutions: tuple[float | None, ...] = (None, None, None)
    """One encoder count of each joint from the measured states [rad], when some were
    interpolated (the fit would infer a fraction of it from them); else None: the fit infers
    it."""


def _columns(names: tuple[str, ...], wanted: list[str], topic: str) -> list[int]:
    missing = [name for name in wanted if name not in names]
    if missing:
        raise ValueError(f'{topic} has no joint(s) {", ".join(missing)} (it has '
                         f'{", ".join(names) or "no names"}; the run configuration\'s '
                         'joint_names say which are joints 1..3)')
    return [names.index(name) for name in wanted]


def read_record(bag: str | os.PathLike[str],
                gear_ratios: tuple[float, ...] | None = None) -> ExperimentRecord:
    """
    Read the voltages and positions of joints 1..3 from a recorded run.

    Parameters
    ----------
    bag
        The run's bag (directory or ``.mcap``).
    gear_ratios
        The joints' gear ratios, for a bag without a run configuration.

    Returns
    -------
    ExperimentRecord
        The longest stretch of consecutive samples with a command and a state each.

    Raises
    ------
    resonant_ctrl.bag.reader.MissingTopicsError
        If the bag lacks ``joint_states`` or ``motor_commands`` (in its namespace).
    ValueError
        If the joints are not found by name, there are fewer than 100 paired samples, or
        the gear ratios are neither recorded nor given.

    """
    reader = BagReader(bag)
    record = reader.metadata_records().get(RUN_CONFIG_RECORD, {})
    config = recorded_run_config(record) if record else None
    namespace = record.get('namespace', '/') or '/'
    states_topic = graph_topic('joint_states', namespace)
    commands_topic = graph_topic('motor_commands', namespace)
    missing = [t for t in (states_topic, commands_topic) if t not in reader.topics]
    if missing:
        raise MissingTopicsError(reader.path, missing, reader.topics)
    values: dict[str, Any] = config.values('controller') if config is not None else {}
    if gear_ratios is None:
        if config is None:
            raise ValueError(f'bag {reader.path} has no run configuration: give the gear '
                             'ratios')
        gear_ratios = tuple(float(values[f'{joint}.gear_ratio']) for joint in JOINTS)
    names = list(values.get('joint_names', JOINTS))
    series = reader.series([states_topic, commands_topic])
    states, commands = series[states_topic], series[commands_topic]
    if states.stamp_ns is None or commands.stamp_ns is None:
        raise ValueError(f'bag {reader.path}: the joint states or commands have no stamps')
    paired = np.intersect1d(states.stamp_ns, commands.stamp_ns)
    if len(paired) < 100:
        raise ValueError(f'bag {reader.path}: only {len(paired)} samples with both a joint '
                         'state and a command of the same stamp (at least 100 needed)')
    step = int(np.median(np.diff(paired)))
    grid = np.arange(int(paired[0]), int(paired[-1]) + 1, step, dtype=np.int64)
    positions = _on_grid(grid, states.stamp_ns,
                         states.values['position'][:, _columns(states.names, names,
                                                               states_topic)])
    efforts = commands.values['effort'][:, _columns(commands.names, names, commands_topic)]
    voltages = _on_grid(grid, commands.stamp_ns, efforts)
    # A state the recording lacks (a sample the simulator or driver skipped, or one the
    # recorder lost) is bridged by interpolation; a command it lacks was not sent, and the
    # amplifier held the last one (a non-finite value counts as missing). A longer gap breaks
    # the record.
    has_state = np.all(np.isfinite(positions), axis=1)
    has_command = np.all(np.isfinite(voltages), axis=1)
    broken = _long_runs(~has_state, MAX_BRIDGED) | _long_runs(~has_command, MAX_BRIDGED)
    edges = np.r_[0, np.flatnonzero(np.diff(broken.astype(np.int8)) != 0) + 1, len(grid)]
    pieces = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if not broken[a]]
    start, stop = max(pieces, key=lambda piece: piece[1] - piece[0])
    while not (has_state[start] and has_command[start]):
        start += 1
    while not has_state[stop - 1]:
        stop -= 1
    if stop - start < 100:
        raise ValueError(f'bag {reader.path}: the longest stretch without a gap of more than '
                         f'{MAX_BRIDGED} samples has {stop - start} samples (at least 100 '
                         'needed)')
    kept = slice(start, stop)
    bridged = int(np.count_nonzero(~has_state[kept]))
    held = int(np.count_nonzero(~has_command[kept]))
    positions, voltages = positions[kept].copy(), voltages[kept].copy()
    resolutions: tuple[float | None, ...] = (None,) * len(JOINTS)
    if bridged:
        present = np.flatnonzero(has_state[kept])
        resolutions = tuple(_resolution(positions[present, j]) for j in range(len(JOINTS)))
        for j in range(len(JOINTS)):
            positions[:, j] = np.interp(np.arange(len(positions)), present, positions[present, j])
    mode = config.mode if config is not None else 'unknown'
    delay_ns = 0
    if mode == 'realtime':
        # A realtime command is applied from its arrival, not from its state's instant: each
        # sample's voltage is the mean of what was applied over it. The controller's send time
        # (the bag's publish time) stands for the arrival: the transport adds tens of µs, the
        # recorder's own receive time is later by up to milliseconds.
        voltages = applied_voltages(grid[kept], step, commands.stamp_ns, commands.publish_ns,
                                    efforts)
        delay_ns = int(np.median(np.maximum(commands.publish_ns - commands.stamp_ns, 0)))
    else:
        for k in np.flatnonzero(~has_command[kept]):
            voltages[k] = voltages[k - 1]
    return ExperimentRecord(
        time=(grid[kept] - grid[start]) * 1e-9, voltages=voltages, positions=positions,
        joint_names=tuple(names), gear_ratios=tuple(gear_ratios),
        mode=mode, skipped=len(grid) - (stop - start), config=config, bridged=bridged,
        held=held, resolutions=resolutions, delay_s=delay_ns * 1e-9)


def applied_voltages(grid: np.ndarray, step: int, stamps: np.ndarray, arrivals: np.ndarray,
                     voltages: np.ndarray) -> np.ndarray:
    """
    Return the mean voltage applied over each sample ``[grid_k, grid_k + step)`` [V].

    Each command (``stamps``, ``voltages`` rows) is applied from its arrival (never before its
    stamp) until the next one arrives; one that arrives after a newer one was applied is
    dropped, as the simulator and a driver drop a stamp out of order. Times in ns.
    """
    order = np.argsort(arrivals, kind='stable')
    start = np.maximum(arrivals[order], stamps[order]).astype(np.int64)
    newest = np.maximum.accumulate(stamps[order])
    keep = stamps[order] >= newest                    # not older than one already applied
    start, values = np.maximum.accumulate(start[keep]), voltages[order][keep]
    finite = np.all(np.isfinite(values), axis=1)
    start, values = start[finite], values[finite]
    # The integral of the applied voltage at each change, then at the sample edges.
    widths = np.diff(start).astype(float) * 1e-9
    cumulative = np.vstack([np.zeros(values.shape[1]),
                            np.cumsum(values[:-1] * widths[:, None], axis=0)])
    edges = np.r_[grid, grid[-1] + step]
    at = np.clip(np.searchsorted(start, edges, side='right') - 1, 0, None)
    integral = cumulative[at] + values[at] * ((edges - start[at]) * 1e-9)[:, None]
    return np.diff(integral, axis=0) / (step * 1e-9)


def _on_grid(grid: np.ndarray, stamps: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Return ``values`` (one row per stamp) at each grid stamp, NaN where there is none."""
    out = np.full((len(grid), values.shape[1]), np.nan)
    index = np.searchsorted(grid, stamps)
    on = (index < len(grid)) & (grid[np.minimum(index, len(grid) - 1)] == stamps)
    out[index[on]] = values[on]
    return out


def _long_runs(missing: np.ndarray, longest: int) -> np.ndarray:
    """Return the samples in runs of ``missing`` longer than ``longest``."""
    out = np.zeros_like(missing)
    edges = np.flatnonzero(np.diff(np.r_[0, missing.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a > longest:
            out[a:b] = True
    return out


def _resolution(position: np.ndarray) -> float | None:
    """Return the smallest non-zero step between the measured positions (one count)."""
    steps = np.abs(np.diff(position))
    steps = steps[steps > 0.0]
    return float(np.min(steps)) if steps.size else None


def friction_shape_window(record: ExperimentRecord) -> tuple[int, int] | None:
    """
    Return the samples where a soft friction's shape is fitted: the tracking after the experiment.

    The feedforward serves tracking runs, whose joints reverse slowly; an excitation's fast
    reversals pass the friction's narrow linear range within a fraction of a sample and bias
    its width. ``None`` (the whole record) for a record without an experiment, or with fewer
    than :data:`MIN_TRACKING_SAMPLES` after it (:data:`SETTLE` after its end).
    """
    if record.config is None or record.config.excitation is None:
        return None
    end = record.config.excitation_start + record.config.excitation.duration + SETTLE
    first = int(np.searchsorted(record.time - record.time[0], end))
    return (first, len(record.time)) if len(record.time) - first >= MIN_TRACKING_SAMPLES else None


def identified_document(record: ExperimentRecord, results: Sequence[JointIdentification]
                        ) -> dict[str, Any]:
    """
    Return the params file of the recorded run with the identified values as the controller's.

    ``jointN.design_K``, ``design_T`` (the controller's model; the simulated ``jointN.K``,
    ``.T`` stay), ``jointN.friction_voltage``, a soft friction's ``jointN.friction_velocity``
    and its shared ``friction_shape`` and ``friction_lead``
    (:func:`~resonant_ctrl.identification.fit.shared_settings`), and ``experiment.kind: none``
    (the configuration runs the arm, not the experiment again).
    """
    from resonant_ctrl.config.files import set_parameter
    from resonant_ctrl.identification.fit import shared_settings
    data: dict[str, Any] = (record.config.document(GRAPH_NODES)
                            if record.config is not None else {})
    set_parameter(data, '/**/controller', 'experiment.kind', 'none')
    for joint, result in zip(JOINTS, results):
        for name, value in result.settings().items():
            parameter = name.split('.', 1)[1]
            set_parameter(data, '/**/controller', f'{joint}.{_WRITTEN.get(parameter, parameter)}',
                          float(value))
    for name, shared in shared_settings(results).items():
        set_parameter(data, '/**/controller', name, shared)
    return data
