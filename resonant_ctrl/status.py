"""
The status lines the nodes log and ``resonant-ctrl run``'s supervisor reacts to (no rclpy).

Both sides of the contract are here: the nodes write each line with its ``format_*`` function
(``motor_sim`` its progress and its last line, every graph node its scheduling, ``mcap_logger``
a failed write and, in lockstep, that it has every planned step), and the supervisor
(:mod:`resonant_ctrl.graph.supervisor`) reads each line of their output with
:func:`parse_status`. A line is found anywhere in a log line, after the logger's prefix
(``[INFO] [1765000000.123] [motor_sim]: ``).
"""

from __future__ import annotations

from dataclasses import dataclass
import re
from typing import Mapping

#: ``motor_sim``'s periodic progress (the supervisor turns it into its progress line).
PROGRESS = re.compile(r'\bprogress step=(\d+) sim_time=([0-9.]+) rtf=([0-9.]+)')
#: ``motor_sim``'s last line once it has run its steps (it then exits by itself).
FINISHED = re.compile(r'\bfinished: (\d+) steps, sim_time=([0-9.]+)')
#: What a node got of real-time scheduling.
SCHEDULING = re.compile(r'\bscheduling: (.*)')
#: The recorder's line for every failed write to the bag (a message's, a flush's, the close's).
RECORDING_FAILED = re.compile(r'\brecording failed: (.*)')
#: The recorder's line once a lockstep run's every planned message has arrived.
RECORDED_EVERY_STEP = re.compile(r'\brecorded every step: (.*)')

#: The kinds of :class:`Status`, in the order :func:`parse_status` tries them.
#: An input of the loop went stale (controller: setpoints or states; simulator: commands).
STALE_INPUT = re.compile(r'setpoints stale|joint states stale|no valid \S*motor_commands')

KINDS = ('progress', 'finished', 'recording_failed', 'recorded_every_step', 'scheduling')


@dataclass(frozen=True)
class Status:
    """
    One status line, parsed.

    Attributes
    ----------
    kind
        One of :data:`KINDS`.
    step
        ``progress`` and ``finished``: the simulator's step; else 0.
    sim_time
        ``progress`` and ``finished``: the simulated time [s]; else 0.
    rtf
        ``progress``: the real-time factor; else NaN.
    text
        ``scheduling``: what the node got; ``recording_failed``: the error;
        ``recorded_every_step``: the counts; else ``''``.

    """

    kind: str
    step: int = 0
    sim_time: float = 0.0
    rtf: float = float('nan')
    text: str = ''


def format_progress(step: int, sim_time: float, rtf: float, extra: str = '') -> str:
    """
    Return the simulator's progress line.

    Parameters
    ----------
    step
        Steps simulated so far.
    sim_time
        Simulated time [s].
    rtf
        Simulated time over wall time.
    extra
        Appended after a space (realtime figures such as ``lag_max=...``), or ``''``.

    Returns
    -------
    str
        ``progress step=N sim_time=S rtf=R[ extra]``.

    """
    line = f'progress step={step} sim_time={sim_time:.3f} rtf={rtf:.3f}'
    return f'{line} {extra}' if extra else line


def format_finished(step: int, sim_time: float, details: str) -> str:
    """
    Return the simulator's last line, once it has run its steps.

    Parameters
    ----------
    step
        Steps simulated.
    sim_time
        Simulated time [s].
    details
        What follows the simulated time (``wall=..., rtf=..., ...``), or ``''``.

    Returns
    -------
    str
        ``finished: N steps, sim_time=S s[, details]``.

    """
    line = f'finished: {step} steps, sim_time={sim_time:.3f} s'
    return f'{line}, {details}' if details else line


def format_scheduling(summary: str) -> str:
    """
    Return a node's scheduling line.

    Parameters
    ----------
    summary
        What it got (:meth:`resonant_ctrl.scheduling.RealtimeStatus.summary`).

    Returns
    -------
    str
        ``scheduling: summary``.

    """
    return f'scheduling: {summary}'


def format_recording_failed(error: str) -> str:
    """
    Return the recorder's line for a failed write to the bag.

    Parameters
    ----------
    error
        What failed and why (and what it means for the bag).

    Returns
    -------
    str
        ``recording failed: error``.

    """
    return f'recording failed: {error}'


def format_recorded_every_step(expected: Mapping[str, int]) -> str:
    """
    Return the recorder's line once a lockstep run's every planned message has arrived.

    Parameters
    ----------
    expected
        The planned message count of each topic.

    Returns
    -------
    str
        ``recorded every step: N on /topic, ...``.

    """
    return 'recorded every step: ' + ', '.join(
        f'{count} on {topic}' for topic, count in expected.items())


def parse_status(line: str) -> Status | None:
    """
    Return the status a log line carries, or None for any other line.

    Parameters
    ----------
    line
        One line of a node's output.

    Returns
    -------
    Status | None
        The first of :data:`KINDS` the line holds.

    """
    match = PROGRESS.search(line)
    if match:
        return Status('progress', step=int(match.group(1)), sim_time=float(match.group(2)),
                      rtf=float(match.group(3)))
    match = FINISHED.search(line)
    if match:
        return Status('finished', step=int(match.group(1)), sim_time=float(match.group(2)))
    match = RECORDING_FAILED.search(line)
    if match:
        return Status('recording_failed', text=match.group(1))
    match = RECORDED_EVERY_STEP.search(line)
    if match:
        return Status('recorded_every_step', text=match.group(1))
    match = SCHEDULING.search(line)
    if match:
        return Status('scheduling', text=match.group(1))
    return None


def before_finished(output: str) -> str:
    """
    Return the part of a run's combined output logged before the simulator's finished line.

    When the path ends the trajectory stops publishing, and the controller may report its
    setpoints stale before it is stopped: the graph ending, not a stall of the loop.
    """
    end = FINISHED.search(output)
    return output[:end.start()] if end else output
