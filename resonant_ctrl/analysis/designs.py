"""
The controller's designs in a recording: when the run was re-tuned, and to what.

The controller publishes every design it puts in force on ``controller/design``
(``std_msgs/String``, JSON, latched): ``what`` (``initial design``, ``re-designed ...``),
``after_stamp_ns`` (the stamp of the last state the previous design answered; ``null`` before
the first cycle), ``omega0`` [rad/s] and ``values``, the controller's parameter values the
design was made from. :func:`resonant_ctrl.config.run.bank_settings` of ``values`` and
``omega0`` is the design itself, so the closed-loop model of a run can re-design at the same
cycle with the same call (:func:`resonant_ctrl.study.model_check.check_tracking`).

No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import os
from typing import Any, Sequence


from resonant_ctrl.analysis.table import RunData, TopicNames
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.config.record import RUN_CONFIG_RECORD

__all__ = ['bag_designs', 'Design', 'recorded_designs', 're_designs']


@dataclass(frozen=True)
class Design:
    """One design the controller put in force."""

    #: What the controller logged (``initial design``, ``re-designed after ...``).
    what: str
    #: Stamp of the last state the previous design answered [ns]; None before the first cycle.
    after_stamp_ns: int | None
    #: ω0 of the design [rad/s].
    omega0: float
    #: The controller's parameter values it was designed from.
    values: dict[str, Any]
    #: When the recorder received it [ns].
    log_ns: int
    #: The controller's ``~/reset``: the same design, its states started again from zero.
    reset: bool = False


def recorded_designs(run: RunData) -> list[Design]:
    """
    Return the designs recorded on ``controller/design``, in the order they were received.

    A message that is not a design document is skipped and named in ``run.warnings``; a bag
    recorded before the topic existed gives an empty list.
    """
    series = run.get(run.names.design)
    if series is None:
        return []
    designs = []
    for text, log_ns in zip(series.values.get('data', ()), series.log_ns):
        try:
            data = json.loads(text)
            after = data['after_stamp_ns']
            design = Design(what=str(data['what']),
                            after_stamp_ns=None if after is None else int(after),
                            omega0=float(data['omega0']), values=dict(data['values']),
                            log_ns=int(log_ns), reset=bool(data.get('reset', False)))
        except (ValueError, TypeError, KeyError) as error:
            run.warnings.append(f'{run.names.design}: a message that is not a design skipped '
                                f'({error!r})')
            continue
        designs.append(design)
    return designs


def bag_designs(path: str | os.PathLike) -> list[Design]:
    """Return the designs of a bag (:func:`recorded_designs`), reading that topic alone."""
    reader = BagReader(path)
    names = TopicNames.in_namespace(
        reader.metadata_records().get(RUN_CONFIG_RECORD, {}).get('namespace', '/'))
    run = RunData(path=reader.path, names=names, series=reader.series([names.design]),
                  topics=dict(reader.topics))
    return recorded_designs(run)


def re_designs(designs: Sequence[Design], t0_ns: int) -> list[Design]:
    """
    Return the designs that changed the controllers while the path ran (from ``t0_ns``).

    The design in force at the first paired stamp is the run's own; every later one whose
    ω0 or values differ from the one before it is a re-design, and every reset counts.
    Repeated publications of the same design are not.
    """
    changes: list[Design] = []
    current: Design | None = None
    for design in designs:
        if design.after_stamp_ns is None or design.after_stamp_ns < t0_ns:
            current = design
            continue
        if current is not None and _same(current, design) and not design.reset:
            continue
        changes.append(design)
        current = design
    return changes


def _same(a: Design, b: Design) -> bool:
    return a.omega0 == b.omega0 and a.values == b.values
