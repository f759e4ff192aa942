"""
An identification record from a bag: each joint's applied voltage and measured position.

The graph's controller answers the joint state stamped ``t_k`` with the command stamped
``t_k``, applied from then until the next sample (lockstep exactly; realtime from its
arrival, a fraction of a sample later). So the record pairs ``/motor_commands`` (effort: the
voltages) with ``/joint_states`` (position) by stamp, on the sample grid, and keeps the longest
stretch without a missing sample. Joints are found by the names the recording carries: the
run configuration's ``joint_names`` (a real arm's driver names), else ``joint1..3``. The gear
ratios come from the recorded run configuration (the fit's ``K`` is the motor's, behind them).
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

#: Settling after an excitation before the soft friction's shape is fitted [s].
SETTLE = 0.2
#: Fewest tracking samples after an excitation for the shape to be fitted there alone.
MIN_TRACKING_SAMPLES = 500
#: The controller's parameter of each identified quantity: the design's model of the motor,
#: which leaves the shared (simulated) jointN.K and jointN.T as they are.
_WRITTEN = {'K': 'design_K', 'T': 'design_T'}

__all__ = ['ExperimentRecord', 'friction_shape_window', 'identified_document', 'read_record']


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
    """Samples left out: outside the longest stretch on the grid with both messages."""
    config: RunConfig | None
    """The recorded run configuration."""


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
    stamps, at_state, at_command = np.intersect1d(states.stamp_ns, commands.stamp_ns,
                                                  return_indices=True)
    if len(stamps) < 100:
        raise ValueError(f'bag {reader.path}: only {len(stamps)} samples with both a joint '
                         'state and a command of the same stamp (at least 100 needed)')
    positions = states.values['position'][at_state][:, _columns(states.names, names,
                                                                states_topic)]
    voltages = commands.values['effort'][at_command][:, _columns(commands.names, names,
                                                                 commands_topic)]
    step = int(np.median(np.diff(stamps)))
    breaks = np.flatnonzero(np.diff(stamps) != step)
    edges = np.r_[0, breaks + 1, len(stamps)]
    longest = int(np.argmax(np.diff(edges)))
    start, stop = int(edges[longest]), int(edges[longest + 1])
    finite = np.all(np.isfinite(positions[start:stop]), axis=1) & np.all(
        np.isfinite(voltages[start:stop]), axis=1)
    if not finite.all():
        stop = start + int(np.argmin(finite))
    kept = slice(start, stop)
    return ExperimentRecord(
        time=(stamps[kept] - stamps[start]) * 1e-9, voltages=voltages[kept],
        positions=positions[kept], joint_names=tuple(names), gear_ratios=tuple(gear_ratios),
        mode=config.mode if config is not None else 'unknown',
        skipped=len(states.stamp_ns) - (stop - start), config=config)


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
