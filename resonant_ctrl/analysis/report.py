"""
Analysis of a recorded run end to end, and its report (``report.md``, ``report.json``, PNGs).

:func:`analyze` reads a bag and computes the per-loop table and the timing, and for a bag with
``motor_sim/load_torque`` (the ``mujoco`` backend) the harmonics of ω0 in the load torque and
the joint error over each path segment's steady loops (:mod:`resonant_ctrl.analysis.spectrum`);
:func:`write_report` writes the report folder, optionally beside a second run (``--compare``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from resonant_ctrl.analysis.spectrum import DEFAULT_HARMONICS, SegmentSpectrum, steady_spectrum
from resonant_ctrl.analysis.table import (
    align,
    Aligned,
    load_run,
    LoopStats,
    omega0_segments,
    PAPER_TABLE1_MM,
    PathSegment,
    RunData,
    TopicNames,
    tracking_table,
    TrackingTable,
    trajectory_period,
)
from resonant_ctrl.analysis.timing import Stats, timing_report, TimingReport
from resonant_ctrl.bag.reader import Progress
from resonant_ctrl.omega0 import period_from_omega0


@dataclass
class Analysis:
    """Everything computed from one bag."""

    run: RunData
    aligned: Aligned
    table: TrackingTable
    timing: TimingReport
    plots: list[Path] = field(default_factory=list)
    #: Per path segment with steady loops, the harmonics of the load torque and the joint
    #: error; ``None`` for a bag without ``motor_sim/load_torque``.
    spectrum: tuple[SegmentSpectrum, ...] | None = None

    @property
    def path(self) -> Path:
        """Return the bag's path."""
        return self.run.path

    @property
    def truncated(self) -> bool:
        """Return whether the bag was not closed (its last chunk is lost)."""
        return self.run.truncated

    def to_dict(self) -> dict[str, Any]:
        """Return the JSON content of the report."""
        data: dict[str, Any] = {
            'bag': str(self.path),
            'truncated': self.truncated,
            'warnings': list(self.run.warnings),
            'topics': {name: {'type': info.type_name, 'count': info.count}
                       for name, info in sorted(self.run.topics.items())},
            'run_metadata': {k: v for k, v in self.run.metadata.items() if k != 'rosbag2'},
            'table': self.table.to_dict(),
            'timing': self.timing.to_dict(),
            'plots': [p.name for p in self.plots],
        }
        if self.spectrum is not None:
            data['spectrum'] = [segment.to_dict() for segment in self.spectrum]
        return data


def load_spectrum(aligned: Aligned, table: TrackingTable,
                  harmonics: int = DEFAULT_HARMONICS) -> tuple[SegmentSpectrum, ...] | None:
    """
    Return the harmonics of the load torque and the joint error per path segment.

    Each segment's complete loops from loop 2 on are the window, its ω0 the fundamental
    (:func:`~resonant_ctrl.analysis.spectrum.steady_spectrum`); a segment without such a loop
    has none.

    Parameters
    ----------
    aligned
        The paired signals; ``None`` is returned when they hold no load torque.
    table
        The per-loop figures and segments.
    harmonics
        Highest harmonic ``K``.

    Returns
    -------
    tuple[SegmentSpectrum, ...] | None
        The segments' spectra (possibly none), or ``None`` without load torques.

    """
    if not len(aligned.load_t):
        return None
    names = aligned.joint_names or tuple(f'joint{j + 1}'
                                         for j in range(aligned.load_torque.shape[1]))
    width = min(len(names), aligned.load_torque.shape[1])
    errors = aligned.joint_error if aligned.joint_names else None
    out = []
    for segment in table.segments:
        spectrum = steady_spectrum(
            segment.index, segment.omega0_rad_s,
            [(loop.loop, loop.start_s, loop.end_s) for loop in segment.loops if loop.complete],
            names[:width], aligned.load_t, aligned.load_torque[:, :width],
            aligned.joint_t if errors is not None else None,
            errors[:, :width] if errors is not None else None, harmonics)
        if spectrum is not None:
            out.append(spectrum)
    return tuple(out)


def analyze(path: str | os.PathLike, period_s: float | None = None,
            names: TopicNames | None = None, progress: Progress | None = None,
            late_threshold_s: float | None = None,
            harmonics: int = DEFAULT_HARMONICS) -> Analysis:
    """
    Read a bag and compute its per-loop table and timing.

    Parameters
    ----------
    path
        Bag directory or ``.mcap`` file.
    period_s
        Trajectory period [s] for the whole run; when ``None``, each ``/trajectory/omega0``
        message starts a path segment with its period
        (:func:`~resonant_ctrl.analysis.table.omega0_segments`).
    names
        Topic names.
    progress
        ``progress(done, total)`` while reading.
    late_threshold_s
        Latency above which a command is late [s]; one control period by default.
    harmonics
        Highest harmonic of ω0 in the load torque and joint error spectrum (bags with
        ``motor_sim/load_torque`` only).

    Returns
    -------
    Analysis
        The results (no plots yet: see :func:`write_report`).

    Raises
    ------
    resonant_ctrl.bag.reader.BagReadError
        If the path is not a bag or lacks the tip topics (``MissingTopicsError``).
    ValueError
        If there is no period, or the tip topics share no stamp.

    """
    run = load_run(path, names, progress)
    period, source = trajectory_period(run, period_s)
    aligned = align(run)
    # Loops by the period in force: one segment per ω0 change (--period: one segment).
    changes = omega0_segments(run, aligned.t0_ns) if period_s is None else []
    if changes:
        period = period_from_omega0(changes[0].omega0_rad_s)
    table = tracking_table(aligned, period, source, changes)
    return Analysis(run=run, aligned=aligned, table=table,
                    timing=timing_report(run, late_threshold_s),
                    spectrum=load_spectrum(aligned, table, harmonics))


# --------------------------------------------------------------------------------------------
# text


def _num(value: float | None, fmt: str = '.4g') -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '–'
    return format(value, fmt)


def _joints(values: Sequence[float], fmt: str = '.3g') -> str:
    return ' '.join(_num(v, fmt) for v in values) if values else '–'


def _stats(stats: Stats | None, fmt: str = '.1f') -> str:
    if stats is None:
        return '–'
    return f'{_num(stats.p50, fmt)} / {_num(stats.p99, fmt)} / {_num(stats.max, fmt)}'


def table_rows(table: TrackingTable,
               loops: Sequence[LoopStats] | None = None) -> list[list[str]]:
    """
    Return the per-loop table as text cells, header first.

    Parameters
    ----------
    table
        The per-loop figures.
    loops
        The loops to show (one segment's); every loop of the table by default.

    Returns
    -------
    list[list[str]]
        Rows of cells.

    """
    rows = [['loop', 'window [s]', 'samples', 'max [mm]', 'paper [mm]', 'max/paper',
             'rms [mm]', 'joint max |e| [rad]', 'peak |V|']]
    for loop in table.loops if loops is None else loops:
        window = f'{loop.start_s:.3f}–{loop.end_s:.3f}' + ('' if loop.complete else ' (part)')
        rows.append([
            str(loop.loop), window, str(loop.samples), _num(loop.max_error_mm, '.5g'),
            _num(loop.paper_max_error_mm, '.5g'), _num(loop.ratio_to_paper, '.3g'),
            _num(loop.rms_error_mm), _joints(loop.joint_max_error_rad),
            _num(loop.peak_voltage_max_v, '.3g')])
    return rows


def segment_line(segment: PathSegment) -> str:
    """
    Return the one-line description of a path segment.

    Parameters
    ----------
    segment
        The segment.

    Returns
    -------
    str
        Start stamp and time, ω0, period and loops; for a later segment a note that its
        loop 1 holds the switch transient.

    """
    text = (f'segment {segment.index}: from stamp {segment.start_ns} ns '
            f'(t = {segment.start_s:.3f} s) to t = {segment.end_s:.3f} s, '
            f'ω0 = {segment.omega0_rad_s:.6g} rad/s, period {segment.period_s:.6g} s, '
            f'{len(segment.loops)} loop(s)')
    return text + ('; loop 1 includes the switch transient' if segment.index > 1 else '')


def _segmented(table: TrackingTable) -> bool:
    return len(table.segments) > 1


def _text_table(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return '\n'.join('  '.join(c.rjust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def _md_table(rows: list[list[str]]) -> str:
    def line(cells: list[str]) -> str:
        return '| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |'

    return '\n'.join([line(rows[0]), '|' + '---|' * len(rows[0])] + [line(r) for r in rows[1:]])


def timing_rows(timing: TimingReport) -> list[list[str]]:
    """
    Return the per-topic timing as text cells, header first.

    Parameters
    ----------
    timing
        The timing figures.

    Returns
    -------
    list[list[str]]
        Rows of cells.

    """
    rows = [['topic', 'count', 'rate [Hz]', 'period [µs]', 'jitter log p50/p99/max [µs]',
             'jitter stamp p50/p99/max [µs]', 'log−publish p50/p99/max [µs]']]
    for t in timing.topics:
        rows.append([t.topic, str(t.count), _num(t.rate_hz, '.1f'), _num(t.period_us, '.1f'),
                     _stats(t.log_jitter_us), _stats(t.stamp_jitter_us),
                     _stats(t.transport_us)])
    return rows


def control_lines(timing: TimingReport) -> list[str]:
    """
    Return the control-loop timing as lines of text.

    Parameters
    ----------
    timing
        The timing figures.

    Returns
    -------
    list[str]
        One fact a line; a single line saying so when there are no states and commands.

    """
    c = timing.control
    if c is None:
        return ['control loop: no stamped /joint_states and /motor_commands']
    lines = [
        f'control period (stamps): {_num(c.period_us, ".1f")} µs; states {c.states}, '
        f'commands {c.commands}, answered {c.answered}',
        f'state → command latency p50/p99/max: {_stats(c.latency_us)} µs',
        f'late (> {_num(c.late_threshold_us, ".0f")} µs): {c.late}; missed (no command): '
        f'{c.missed}; gaps in /joint_states: {c.gaps} ({c.gap_cycles} cycles); '
        f'commands without a state: {c.unmatched_commands}',
    ]
    base = timing.time_base
    if base is not None and base.wall_clock:
        lines.append(
            f'time base (/joint_states stamp vs recorder clock): sim/wall '
            f'{base.sim_wall_ratio:.6f}, state age at the recorder p50/p99/max '
            f'{_stats(base.lag_us)} µs, last {base.end_lag_us:.0f} µs, drift over the run '
            f'{base.drift_us:.0f} µs')
    return lines


def _loops_text(loops: Sequence[int]) -> str:
    return f'loop {loops[0]}' if len(loops) == 1 else f'loops {loops[0]}–{loops[-1]}'


def spectrum_heading(spectrum: SegmentSpectrum) -> str:
    """
    Return the window of a segment's spectrum in words.

    Parameters
    ----------
    spectrum
        The segment's spectrum.

    Returns
    -------
    str
        Segment, loops, window and ω0.

    """
    return (f'segment {spectrum.segment}, {_loops_text(spectrum.loops)} '
            f'(t = {spectrum.start_s:.3f}–{spectrum.end_s:.3f} s), '
            f'ω0 = {spectrum.omega0_rad_s:.6g} rad/s, k = 0..{spectrum.harmonics}')


def spectrum_lines(spectrum: SegmentSpectrum) -> list[str]:
    """
    Return the load torque and the limiting harmonic of each joint's error as lines of text.

    Parameters
    ----------
    spectrum
        The segment's spectrum.

    Returns
    -------
    list[str]
        A line for the load torque (the constant and the largest harmonic from k = 1 on, per
        joint) and one for the joint errors (the harmonic with the largest share of each
        joint's mean square error, its amplitude and share, and the share of k = 0..K).

    """
    lines = []
    load = spectrum.load_torque_nm
    if load.size:
        parts = []
        for j, name in enumerate(spectrum.joint_names):
            k = 1 + int(np.argmax(load[1:, j])) if len(load) > 1 else 0
            parts.append(f'{name} {load[0, j] * 1e3:.3g} (k=0), {load[k, j] * 1e3:.3g} (k={k})')
        lines.append('load torque [mN m]: ' + '; '.join(parts))
    if spectrum.limiting:
        lines.append(f'joint error, largest harmonic [µrad] (its share of the mean square; that '
                     f'of k = 0..{spectrum.harmonics}): ' + '; '.join(
                         f'{h.joint} k={h.harmonic} {h.amplitude_rad * 1e6:.3g} '
                         f'({_num(h.share * 100, ".0f")} %; {_num(h.captured * 100, ".0f")} %)'
                         for h in spectrum.limiting))
    return lines


def spectrum_rows(spectrum: SegmentSpectrum) -> list[list[str]]:
    """
    Return a segment's harmonics as text cells, header first: a row per ``k``.

    Parameters
    ----------
    spectrum
        The segment's spectrum.

    Returns
    -------
    list[list[str]]
        ``k``, the load torque per joint [mN m], the joint error per joint [µrad].

    """
    names = spectrum.joint_names
    load, error = spectrum.load_torque_nm, spectrum.joint_error_rad
    rows = [['k'] + [f'load {n} [mN m]' for n in names if load.size]
            + [f'error {n} [µrad]' for n in names if error.size]]
    for k in range(spectrum.harmonics + 1):
        rows.append([str(k)] + [_num(v * 1e3, '.4g') for v in (load[k] if load.size else ())]
                    + [_num(v * 1e6, '.4g') for v in (error[k] if error.size else ())])
    return rows


def format_summary(analysis: Analysis) -> str:
    """
    Return the terminal summary: Table 1 beside the paper, then the timing.

    Parameters
    ----------
    analysis
        The results.

    Returns
    -------
    str
        Plain text.

    """
    table = analysis.table
    paper = f'paper: loop 1 {PAPER_TABLE1_MM[0]} mm, loops 2+ {PAPER_TABLE1_MM[1]} mm'
    if _segmented(table):
        parts = [f'Table 1 — tip error per loop, {len(table.segments)} path segments (ω0 from '
                 f'{table.period_source}); {paper}']
        for segment in table.segments:
            parts += [segment_line(segment), _text_table(table_rows(table, segment.loops))]
    else:
        parts = [f'Table 1 — tip error per loop; period {table.period_s:.6g} s '
                 f'(ω0 = {table.omega0_rad_s:.6g} rad/s, from {table.period_source}); '
                 f'{paper}', _text_table(table_rows(table))]
    if analysis.spectrum is not None:
        parts += ['', 'Harmonics of ω0 over the steady loops (report.md: every k)']
        for spectrum in analysis.spectrum:
            parts += [spectrum_heading(spectrum)] + spectrum_lines(spectrum)
        if not analysis.spectrum:
            parts.append('no complete loop from loop 2 on: no spectrum')
    parts += ['', 'Timing', _text_table(timing_rows(analysis.timing))]
    parts += control_lines(analysis.timing)
    return '\n'.join(parts)


def compare_rows(a: Analysis, b: Analysis) -> list[list[str]]:
    """
    Return the side-by-side per-loop table of two runs, header first.

    Parameters
    ----------
    a, b
        The two runs.

    Returns
    -------
    list[list[str]]
        Rows of cells.

    """
    rows = [['loop', f'max [mm] {a.path.name}', f'max [mm] {b.path.name}', 'paper [mm]',
             f'rms [mm] {a.path.name}', f'rms [mm] {b.path.name}']]
    la, lb = _loops_by_segment(a.table), _loops_by_segment(b.table)
    segmented = _segmented(a.table) or _segmented(b.table)
    for k in sorted(set(la) | set(lb)):
        x, y = la.get(k), lb.get(k)
        rows.append([f'{k[0]}.{k[1]}' if segmented else str(k[1]),
                     _num(x.max_error_mm) if x else '–',
                     _num(y.max_error_mm) if y else '–', _num((x or lb[k]).paper_max_error_mm),
                     _num(x.rms_error_mm) if x else '–', _num(y.rms_error_mm) if y else '–'])
    ca, cb = a.timing.control, b.timing.control
    if ca is not None and cb is not None:
        rows.append(['latency p50/p99/max [µs]', _stats(ca.latency_us), _stats(cb.latency_us),
                     '', '', ''])
        rows.append(['late / missed', f'{ca.late} / {ca.missed}', f'{cb.late} / {cb.missed}',
                     '', '', ''])
    return rows


def _loops_by_segment(table: TrackingTable) -> dict[tuple[int, int], LoopStats]:
    """Return the loops keyed by (segment, loop); a table without segments is segment 1."""
    if not table.segments:
        return {(1, loop.loop): loop for loop in table.loops}
    return {(segment.index, loop.loop): loop for segment in table.segments
            for loop in segment.loops}


def render_markdown(analysis: Analysis, compare: Analysis | None = None) -> str:
    """
    Return ``report.md``.

    Parameters
    ----------
    analysis
        The results (with :attr:`Analysis.plots` filled for the figure links).
    compare
        A second run for the side-by-side table.

    Returns
    -------
    str
        Markdown.

    """
    run, table = analysis.run, analysis.table
    if _segmented(table):
        extent = (f'{len(table.segments)} path segments, {len(table.loops)} loop(s) (ω0 from '
                  f'`{table.period_source}`)')
    else:
        extent = (f'{len(table.loops)} loop(s) of {table.period_s:.6g} s (ω0 = '
                  f'{table.omega0_rad_s:.6g} rad/s, from `{table.period_source}`)')
    lines = [f'# Tracking report: {analysis.path.name}', '',
             f'- bag: `{analysis.path}`',
             f'- duration (stamps): {table.duration_s:.3f} s, {extent}',
             f'- tip samples paired by stamp: {int(sum(lp.samples for lp in table.loops))}; '
             f'reference without actual: {table.unpaired_reference}, actual without reference: '
             f'{table.unpaired_actual}',
             f'- actual tip: {table.actual_source or "–"}']
    if analysis.truncated:
        lines.append('- **the bag was not closed** (recording crashed or was killed): only its '
                     'complete chunks were read')
    for text in run.warnings:
        lines.append(f'- warning: {text}')
    lines += ['', '## Table 1: maximum tip error per loop', '',
              f'The paper: loop 1 {PAPER_TABLE1_MM[0]} mm, loops 2, 3, 4, 5 … '
              f'{PAPER_TABLE1_MM[1]} mm. Joint errors are measured − setpoint, joints '
              f'{", ".join(table.joint_names) or "–"}.', '']
    if _segmented(table):
        lines += ['The loops are cut by the period in force: each `/trajectory/omega0` message '
                  'starts a path segment at the first reference published after it.', '']
        for segment in table.segments:
            heading = segment_line(segment)
            lines += [f'### {heading[:1].upper()}{heading[1:]}', '',
                      _md_table(table_rows(table, segment.loops)), '']
    else:
        lines += [_md_table(table_rows(table)), '']
    if analysis.spectrum is not None:
        lines += spectrum_markdown(analysis.spectrum)
    lines += ['## Timing', '',
              'Jitter is |Δt − T| between consecutive messages, T the nominal period (the mean '
              'interval without gaps); "log" is the receive time of the recorder, "stamp" the '
              'header stamp (sim time); log−publish is the transport delay.', '',
              _md_table(timing_rows(analysis.timing)), '']
    lines += [f'- {line}' for line in control_lines(analysis.timing)]
    config = {k: v for k, v in run.metadata.items() if k != 'rosbag2'}
    if config:
        lines += ['', '## Run configuration (MCAP metadata)', '']
        for name, values in sorted(config.items()):
            lines.append(f'- `{name}`: ' + ', '.join(f'{k} = {v}' for k, v in values.items()))
    if compare is not None:
        lines += ['', f'## Comparison with {compare.path.name}', '',
                  f'- other bag: `{compare.path}` (period {compare.table.period_s:.6g} s)', '',
                  _md_table(compare_rows(analysis, compare))]
    if analysis.plots:
        lines += ['', '## Figures', '']
        lines += [f'![{p.stem}]({p.name})' for p in analysis.plots]
    return '\n'.join(lines) + '\n'


def spectrum_markdown(spectra: Sequence[SegmentSpectrum]) -> list[str]:
    """
    Return the report's section on the harmonics of the load torque and the joint error.

    Parameters
    ----------
    spectra
        The segments' spectra.

    Returns
    -------
    list[str]
        Markdown lines, ending with an empty one.

    """
    lines = ['## Harmonics of ω0: load torque and joint error', '',
             'Amplitudes at k ω0 (least squares over the complete loops from loop 2 on of each '
             'path segment, with its ω0): the load torque on each motor shaft '
             '(`motor_sim/load_torque`) and the joint error (setpoint against state; the '
             'amplitudes do not depend on the sign). A joint’s error is limited by the '
             'harmonic with the largest share of its mean square over the window (Parseval: '
             'c0² for k = 0, A²/2 for k ≥ 1); the share of k = 0..K together says how much '
             'lies above K.', '']
    if not spectra:
        lines += ['No path segment has a complete loop from loop 2 on: no spectrum.', '']
    for spectrum in spectra:
        heading = spectrum_heading(spectrum)
        lines += [f'### {heading[:1].upper()}{heading[1:]}', '',
                  _md_table(spectrum_rows(spectrum)), '']
        lines += [f'- {line}' for line in spectrum_lines(spectrum)] + ['']
    return lines


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote."""

    folder: Path
    markdown: Path
    json: Path
    plots: tuple[Path, ...]


def write_report(analysis: Analysis, out_dir: str | os.PathLike,
                 compare: Analysis | None = None, plots: bool = True) -> ReportFiles:
    """
    Write ``report.md``, ``report.json`` and (optionally) the PNGs into a folder.

    Parameters
    ----------
    analysis
        The results; its :attr:`Analysis.plots` is set to the figures written.
    out_dir
        The folder (created if missing).
    compare
        A second run for the side-by-side table.
    plots
        Whether to draw the figures.

    Returns
    -------
    ReportFiles
        The paths.

    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if plots:
        from resonant_ctrl.analysis.plots import make_plots
        analysis.plots = make_plots(analysis.run, analysis.aligned, analysis.table, out)
    data = analysis.to_dict()
    if compare is not None:
        data['compare'] = compare.to_dict()
    md_path, json_path = out / 'report.md', out / 'report.json'
    md_path.write_text(render_markdown(analysis, compare), encoding='utf-8')
    json_path.write_text(json.dumps(data, indent=2, allow_nan=False) + '\n', encoding='utf-8')
    return ReportFiles(folder=out, markdown=md_path, json=json_path,
                       plots=tuple(analysis.plots))
