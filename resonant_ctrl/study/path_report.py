"""
Every path and speed law: the steady tip error of three tunings, and the harmonic that limits it.

For each ``path.kind`` × ``speed.law`` (issue 14 §4) :func:`path_case` reports three tunings:
the paper's (H = 1, λ = 10 T), H = 2 at λ = 10 T, and the tuner's pick
(:func:`~resonant_ctrl.study.tuning.best` of :func:`~resonant_ctrl.study.tuning.sweep` within
``Ms <= 1.6``, no voltage saturation). Each :class:`TuningResult` has the largest tip error from
loop 2 on, the peak voltage, Ms, and the harmonic of ω0 that dominates the steady tip error
(:func:`harmonic_fit` of the error vector over loop 2). The cosine speed law is
``speed.amplitude`` 0.3, ``speed.harmonic`` 1 (:data:`COSINE`).

``python -m resonant_ctrl.study.path_report [CONFIG] [--json] [--loops N] [--kinds ...]
[--laws ...] [--factors ...] [--harmonics ...] [--ms-max M] [--jobs N | --scheduler ADDRESS]``
prints the table of docs/design.md, "Every path and speed law"; the tuner's candidates run in
parallel as those of ``resonant-ctrl tune`` do.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
import os
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike
from resonant_ctrl.config.run import load_run_config, RunConfig
from resonant_ctrl.omega0 import omega0_from_period
from resonant_ctrl.study.simulation import simulate_run, tuned
from resonant_ctrl.study.tuning import best, Candidate, sweep

#: Every ``path.kind``, in the order of docs/paths.md.
PATH_KINDS = ('ellipse', 'plane_ellipse', 'circle', 'lemniscate', 'rounded_rectangle',
              'lissajous')
#: The speed laws reported.
SPEED_LAWS = ('constant', 'cosine')
#: The cosine law's settings: ``v = v0 (1 + 0.3 cos(2π s / L))``, one cycle per loop.
COSINE = {'speed.amplitude': 0.3, 'speed.harmonic': 1}
#: λ / T of the tuner's grid (the paper's 10 among them; 15 and 20: H = 2 within Ms <= 1.6).
REPORT_FACTORS = (2.0, 3.0, 4.0, 6.0, 10.0, 15.0, 20.0)
#: Numbers of resonant pairs of the tuner's grid.
REPORT_HARMONICS = (1, 2)
#: The robustness bound of the tuner's pick.
REPORT_MS_MAX = 1.6
#: The paper's λ / T.
PAPER_FACTOR = 10.0
#: Harmonics of ω0 fitted to the steady tip error.
FIT_HARMONICS = 40


@dataclass(frozen=True)
class HarmonicFit:
    """
    The harmonics of ω0 of a periodic vector signal (a least-squares fit over one period).

    Attributes
    ----------
    amplitudes
        For ``k = 0..K``: the largest norm over a period of harmonic ``k``'s vector
        ``a_k cos(k ω0 t) + b_k sin(k ω0 t)`` (``|c_0|`` for ``k = 0``) [the signal's unit].
    peak
        The largest norm of the signal over the fitted samples.
    residual
        The largest norm of what the fit leaves (harmonics above ``K``, rounding).

    """

    amplitudes: tuple[float, ...]
    peak: float
    residual: float

    @property
    def dominant(self) -> int:
        """Return the harmonic ``k >= 1`` with the largest amplitude."""
        return int(np.argmax(self.amplitudes[1:])) + 1

    @property
    def dominant_amplitude(self) -> float:
        """Return the amplitude of :attr:`dominant`."""
        return self.amplitudes[self.dominant]

    @property
    def share(self) -> float:
        """Return :attr:`dominant_amplitude` over :attr:`peak` (0 for a zero signal)."""
        return self.dominant_amplitude / self.peak if self.peak > 0.0 else 0.0

    @property
    def residual_share(self) -> float:
        """Return :attr:`residual` over :attr:`peak`: what the K harmonics leave unexplained."""
        return self.residual / self.peak if self.peak > 0.0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Return plain data for JSON."""
        data = asdict(self)
        data.update(dominant=self.dominant, dominant_amplitude=self.dominant_amplitude,
                    share=self.share, residual_share=self.residual_share)
        return data


def harmonic_fit(time: ArrayLike, values: ArrayLike, omega0: float,
                 count: int = FIT_HARMONICS) -> HarmonicFit:
    """
    Fit ``c_0 + sum_k (a_k cos k ω0 t + b_k sin k ω0 t)``, k = 1..K, by least squares.

    Parameters
    ----------
    time
        Sample instants [s], shape ``(n,)``: one whole period (or more), ``n > 2 K + 1``.
    values
        The signal, shape ``(n,)`` or ``(n, m)`` (a vector per sample, e.g. the tip error).
    omega0
        Fundamental [rad/s], ``> 0``.
    count
        Highest harmonic ``K``, ``>= 1``.

    Returns
    -------
    HarmonicFit
        Each harmonic's amplitude: the largest singular value of ``[a_k b_k]`` (``m × 2``),
        i.e. the largest norm its vector reaches; for a scalar signal ``hypot(a_k, b_k)``.

    Raises
    ------
    ValueError
        If ``omega0`` or ``count`` is out of range, or the shapes disagree.

    """
    if not (omega0 > 0.0 and math.isfinite(omega0)) or count < 1:
        raise ValueError(f'omega0 must be a finite number > 0 rad/s and count >= 1, '
                         f'got {omega0!r}, {count!r}')
    t = np.asarray(time, dtype=float)
    y = np.asarray(values, dtype=float)
    y = y.reshape(len(y), -1) if y.ndim != 2 else y
    if t.ndim != 1 or y.shape[0] != t.shape[0]:
        raise ValueError(f'time has shape {t.shape}, values {np.shape(values)}: '
                         'one sample per instant')
    if t.shape[0] <= 2 * count + 1:
        raise ValueError(f'{t.shape[0]} samples cannot determine {2 * count + 1} coefficients')
    columns = [np.ones_like(t)]
    for k in range(1, count + 1):
        columns += [np.cos(k * omega0 * t), np.sin(k * omega0 * t)]
    basis = np.column_stack(columns)
    coefficients = np.linalg.lstsq(basis, y, rcond=None)[0]
    amplitudes = [float(np.linalg.norm(coefficients[0]))]
    for k in range(1, count + 1):
        pair = np.column_stack([coefficients[2 * k - 1], coefficients[2 * k]])
        amplitudes.append(float(np.linalg.svd(pair, compute_uv=False)[0]))
    residual = y - basis @ coefficients
    return HarmonicFit(amplitudes=tuple(amplitudes),
                       peak=float(np.linalg.norm(y, axis=1).max()),
                       residual=float(np.linalg.norm(residual, axis=1).max()))


@dataclass(frozen=True)
class TuningResult:
    """
    One tuning on one path: the tuner's figures and the harmonic that limits the error.

    Attributes
    ----------
    label
        ``'paper'`` (H = 1, λ = 10 T), ``'H=2'`` (λ = 10 T) or ``'pick'`` (the tuner's).
    candidate
        The simulation and robustness figures
        (:class:`~resonant_ctrl.study.tuning.Candidate`; ``steady_error_mm`` is the largest
        tip error from loop 2 on).
    harmonics
        The fit of the tip error vector over loop 2 (one whole period from ``t = T``) [mm].

    """

    label: str
    candidate: Candidate
    harmonics: HarmonicFit

    def to_dict(self) -> dict[str, Any]:
        """Return plain data for JSON."""
        return {'label': self.label, 'candidate': self.candidate.to_dict(),
                'harmonics': self.harmonics.to_dict()}


@dataclass(frozen=True)
class PathCase:
    """
    One ``path.kind`` × ``speed.law``: its period and the three tunings.

    Attributes
    ----------
    kind, law
        ``path.kind`` and ``speed.law``.
    period_s
        The trajectory period [s].
    results
        The paper's tuning, H = 2 at λ = 10 T, and the tuner's pick (absent if no candidate
        is feasible).
    feasible_count, candidate_count
        Feasible tunings of the tuner's grid, and the grid's size.

    """

    kind: str
    law: str
    period_s: float
    results: tuple[TuningResult, ...]
    feasible_count: int
    candidate_count: int

    def result(self, label: str) -> TuningResult | None:
        """Return the result labelled ``label``, or ``None``."""
        return next((r for r in self.results if r.label == label), None)

    def to_dict(self) -> dict[str, Any]:
        """Return plain data for JSON."""
        return {'kind': self.kind, 'law': self.law, 'period_s': self.period_s,
                'feasible_count': self.feasible_count,
                'candidate_count': self.candidate_count,
                'results': [r.to_dict() for r in self.results]}


def path_overrides(kind: str, law: str) -> dict[str, dict[str, Any]]:
    """
    Return the ``-p`` overrides ``{'/**': {...}}`` that select a path and a speed law.

    Raises
    ------
    ValueError
        For an unknown kind or law.

    """
    if kind not in PATH_KINDS:
        raise ValueError(f'path.kind must be one of {", ".join(PATH_KINDS)}, got {kind!r}')
    if law not in SPEED_LAWS:
        raise ValueError(f'speed.law must be one of {", ".join(SPEED_LAWS)}, got {law!r}')
    values: dict[str, Any] = {'path.kind': kind, 'speed.law': law}
    if law == 'cosine':
        values.update(COSINE)
    return {'/**': values}


def steady_fit(config: RunConfig, lambda_factor: float, harmonics: int, loops: float,
               count: int = FIT_HARMONICS) -> HarmonicFit:
    """
    Simulate one tuning and fit the tip error vector [mm] over loop 2 (``T <= t < 2 T``).

    Parameters
    ----------
    config
        The run.
    lambda_factor, harmonics
        The tuning (:func:`~resonant_ctrl.study.simulation.tuned`).
    loops
        Loops to simulate, >= 2.
    count
        Highest harmonic fitted.

    Returns
    -------
    HarmonicFit
        With ω0 = 2π / T of the trajectory.

    """
    run_config = tuned(config, lambda_factor, harmonics=harmonics, source='the tuning')
    run = simulate_run(run_config, loops)
    period = run_config.period
    rows = (run.time >= period - 1e-12) & (run.time < 2.0 * period - 1e-12)
    error_mm = (run.actual_tip[rows] - run.reference_tip[rows]) * 1e3
    return harmonic_fit(run.time[rows], error_mm, omega0_from_period(period), count)


def path_case(config: RunConfig | str | os.PathLike, kind: str, law: str,
              factors: Iterable[float] = REPORT_FACTORS,
              harmonics: Sequence[int] = REPORT_HARMONICS, loops: float = 3.0,
              ms_max: float = REPORT_MS_MAX, count: int = FIT_HARMONICS,
              jobs: int | None = None, scheduler: str | None = None) -> PathCase:
    """
    Report the three tunings of one path and speed law.

    The tuner's grid always holds the paper's λ = 10 T and H = 1, 2, so the two fixed tunings
    are taken from the same sweep and the pick is never worse than a feasible paper's tuning.

    Parameters
    ----------
    config
        The run (its ``path.kind``, ``speed.*`` are replaced), or its params file.
    kind, law
        ``path.kind`` and ``speed.law`` (:func:`path_overrides`).
    factors, harmonics
        The tuner's grid of λ / T and H.
    loops
        Loops simulated per tuning, >= 2.
    ms_max
        The pick's robustness bound.
    count
        Highest harmonic fitted to the steady error.
    jobs, scheduler
        Where the tuner's candidates run (:func:`~resonant_ctrl.study.tuning.sweep`): local
        worker processes (default: every core; 1 = in this process) or a Dask scheduler.

    Returns
    -------
    PathCase
        The figures.

    Raises
    ------
    ValueError
        If a value is out of range or a design fails (the message names it).

    """
    if count < 1:
        raise ValueError(f'the fit needs count >= 1 harmonics, got {count}')
    base = config if isinstance(config, RunConfig) else load_run_config(config)
    run = base.with_overrides(path_overrides(kind, law), f'path {kind}, speed {law}')
    grid_factors = sorted({float(f) for f in factors} | {PAPER_FACTOR})
    grid_harmonics = sorted({int(h) for h in harmonics} | {1, 2})
    candidates = sweep(run, grid_factors, grid_harmonics, loops, ms_max, jobs=jobs,
                       scheduler=scheduler)
    by = {(c.lambda_factor, c.harmonics): c for c in candidates}
    chosen = [('paper', by[(PAPER_FACTOR, 1)]), ('H=2', by[(PAPER_FACTOR, 2)])]
    pick = best(candidates)
    if pick is not None:
        chosen.append(('pick', pick))
    fits: dict[tuple[float, int], HarmonicFit] = {}
    results = []
    for label, candidate in chosen:
        key = (candidate.lambda_factor, candidate.harmonics)
        if key not in fits:
            fits[key] = steady_fit(run, key[0], key[1], loops, count)
        results.append(TuningResult(label, candidate, fits[key]))
    return PathCase(kind=kind, law=law, period_s=run.period, results=tuple(results),
                    feasible_count=sum(c.feasible for c in candidates),
                    candidate_count=len(candidates))


def path_report(config: RunConfig | str | os.PathLike,
                kinds: Sequence[str] = PATH_KINDS, laws: Sequence[str] = SPEED_LAWS,
                **options: Any) -> list[PathCase]:
    """
    Return :func:`path_case` for every ``kind`` × ``law`` (``options`` as it takes).

    Raises
    ------
    ValueError
        As :func:`path_case`.

    """
    base = config if isinstance(config, RunConfig) else load_run_config(config)
    return [path_case(base, kind, law, **options) for kind in kinds for law in laws]


def format_table(cases: Sequence[PathCase], ms_max: float = REPORT_MS_MAX) -> str:
    """Return the report as a Markdown table, one row per path × law × tuning."""
    lines = [f'| path.kind | speed.law | tuning | H | λ / T | loops 2+ [mm] | peak \\|u\\| [V] '
             f'| Ms | limiting harmonic k (share of the max) | above K (share) '
             f'| feasible (Ms ≤ {ms_max:g}) |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for case in cases:
        for r in case.results:
            c, fit = r.candidate, r.harmonics
            volts = f'{c.peak_voltage_v:.2f}' + (' (saturates)' if c.saturated else '')
            feasible = 'yes' if c.feasible else ('saturates' if c.saturated else 'Ms too large')
            lines.append(f'| {case.kind} | {case.law} | {r.label} | {c.harmonics} '
                         f'| {c.lambda_factor:g} | {c.steady_error_mm:.5g} | {volts} '
                         f'| {c.ms:.3f} | {fit.dominant} ({fit.share:.2f}) '
                         f'| {fit.residual_share:.2f} | {feasible} |')
        if case.result('pick') is None:
            lines.append(f'| {case.kind} | {case.law} | pick | – | – | none feasible of '
                         f'{case.candidate_count} | | | | | |')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """
    Print the report (``python -m resonant_ctrl.study.path_report``).

    Parameters
    ----------
    argv
        ``[CONFIG] [--json] [--loops N] [--kinds ...] [--laws ...] [--factors ...]
        [--harmonics ...] [--ms-max M] [--fit-harmonics K] [--jobs N | --scheduler ADDRESS]``.

    Returns
    -------
    int
        0, or 2 on invalid input.

    """
    import argparse
    import json
    import sys
    from resonant_ctrl.config import default_config
    parser = argparse.ArgumentParser(
        prog='python -m resonant_ctrl.study.path_report',
        description="Every path.kind x speed.law: the steady tip error of the paper's tuning, "
                    "of H = 2 and of the tuner's pick within Ms <= --ms-max, with the peak "
                    'voltage and the harmonic of omega0 that limits the error (issue 14 §4).')
    parser.add_argument('config', nargs='?', default=None,
                        help='ROS 2 params file (default: config/tracking.yaml)')
    parser.add_argument('--loops', type=float, default=3.0,
                        help='loops simulated per tuning, >= 2 (default 3)')
    parser.add_argument('--kinds', nargs='+', choices=PATH_KINDS, default=list(PATH_KINDS))
    parser.add_argument('--laws', nargs='+', choices=SPEED_LAWS, default=list(SPEED_LAWS))
    parser.add_argument('--factors', type=float, nargs='+', default=list(REPORT_FACTORS),
                        metavar='F', help="lambda/T of the tuner's grid (default: %(default)s)")
    parser.add_argument('--harmonics', type=int, nargs='+', default=list(REPORT_HARMONICS),
                        metavar='H', help="H of the tuner's grid (default: %(default)s)")
    parser.add_argument('--ms-max', type=float, default=REPORT_MS_MAX,
                        help="the pick's bound on Ms (default %(default)s)")
    parser.add_argument('--fit-harmonics', type=int, default=FIT_HARMONICS, metavar='K',
                        help='harmonics of omega0 fitted to the error (default %(default)s)')
    parser.add_argument('--jobs', type=int, default=None, metavar='N',
                        help="local worker processes for the tuner's candidates (default: "
                             'every core; 1 = in this process)')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='run them on this Dask scheduler instead (tcp://host:8786)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    args = parser.parse_args(argv)
    try:
        cases = path_report(args.config or default_config(), args.kinds, args.laws,
                            factors=args.factors, harmonics=args.harmonics, loops=args.loops,
                            ms_max=args.ms_max, count=args.fit_harmonics, jobs=args.jobs,
                            scheduler=args.scheduler)
    except (ValueError, ImportError) as error:
        print(f'path_report: error: {error}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({'ms_max': args.ms_max, 'cosine': COSINE, 'loops': args.loops,
                          'cases': [c.to_dict() for c in cases]}, indent=2))
    else:
        print(format_table(cases, args.ms_max))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
