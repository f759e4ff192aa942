"""
A realtime run against its model: whether the loop did the job its configuration predicts.

A realtime graph answers each state after some delay and, on a loaded machine, late or not at
all (the simulator then holds the last voltage). Its tracking is the closed loop of its own
configuration simulated with the answer's delay (:func:`~resonant_ctrl.study.simulation.
simulate_run`, ``delay`` = the recorded median latency, below one period), plus what the
late cycles cost. A loop that tracks many times worse than that model did not do its job,
whatever its time base: :func:`check_tracking` says so, and ``resonant-ctrl run`` fails such a
run (exit 1) rather than report success.

The model's loop 1 is the start transient; from loop 2 on it is periodic, so two simulated
loops give the bound of every later loop. A run re-tuned while it ran (``controller/design``,
:mod:`resonant_ctrl.analysis.designs`) is modelled with the same re-designs at the same
cycles, loop by loop: the re-tune's transient is then the model's too, and a stall is not.
A path switch (a new ω0) starts a path segment that this model does not follow: the loops
from the one the switch falls in are left unchecked, and :attr:`TrackingCheck.unchecked`
says so.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from resonant_ctrl.analysis.designs import Design
from resonant_ctrl.config.run import bank_settings, RunConfig
from resonant_ctrl.loop.closed_loop import Retune
from resonant_ctrl.study.simulation import simulate_run

#: A realtime loop that tracks more than this many times worse than its model failed. Normal
#: runs on this 2-core VM reach 1.0-1.2x (docs/performance.md); 10x leaves room for a loaded
#: machine, while a loop that saturates from late answers (20x and more) is caught.
REALTIME_ERROR_FACTOR = 10.0


@dataclass(frozen=True)
class TrackingCheck:
    """
    The measured max tip error per loop against the model's.

    Attributes
    ----------
    measured_mm
        Maximum tip error of each recorded loop [mm].
    model_mm
        The model's bound for the same loops [mm]: its loop 1, then its loop 2 for every later
        loop.
    delay_s
        The answer delay the model was simulated with [s].
    factor
        The allowed ratio measured / model.

    """

    measured_mm: tuple[float, ...]
    model_mm: tuple[float, ...]
    delay_s: float
    factor: float
    #: Re-designs the model made, as (loop, what the controller logged).
    retunes: tuple[tuple[int, str], ...] = ()
    #: Why the last loops were not compared ('' when every loop was).
    unchecked: str = ''

    def problem(self) -> str:
        """Return the first loop that tracked worse than ``factor`` times its model, or ''."""
        for loop, (got, model) in enumerate(zip(self.measured_mm, self.model_mm), start=1):
            if not got <= self.factor * model:
                return (f'loop {loop} max tip error {got:.4g} mm, {got / model:.1f} times the '
                        f'{model:.4g} mm of its model (the closed loop of the run '
                        f'configuration with a {self.delay_s * 1e3:.3g} ms answer delay; bound '
                        f'{self.factor:g} times)')
        return ''


def check_tracking(config: RunConfig, measured_mm: Sequence[float], delay_s: float,
                   factor: float = REALTIME_ERROR_FACTOR, designs: Sequence[Design] = (),
                   t0_ns: int = 0) -> TrackingCheck:
    """
    Compare a realtime run's max tip error per loop with its model's.

    Parameters
    ----------
    config
        The run's configuration (the recorded one).
    measured_mm
        Maximum tip error of each recorded loop [mm] (Table 1 of the bag).
    delay_s
        The run's answer delay (median state-to-command latency) [s]; clamped to
        ``[0, 0.9 ts]``, the range a sampled loop with an input delay models.
    factor
        Allowed ratio measured / model, > 1.
    designs, t0_ns
        The run's re-designs after its first paired stamp ``t0_ns``
        (:func:`~resonant_ctrl.analysis.designs.re_designs`); each takes effect in the model
        at the cycle after the last one its predecessor answered.

    Returns
    -------
    TrackingCheck
        The figures; its :meth:`~TrackingCheck.problem` is '' for a run that did its job.

    Raises
    ------
    ValueError
        If ``factor`` is not a finite number > 1, or the model cannot be simulated.

    """
    if not (factor > 1.0 and math.isfinite(factor)):
        raise ValueError(f'factor must be a finite number > 1, got {factor!r}')
    measured = tuple(float(e) for e in measured_mm)
    delay = min(max(float(delay_s), 0.0), 0.9 * config.ts) if math.isfinite(delay_s) else 0.0
    if not measured:
        return TrackingCheck((), (), delay, factor)
    retunes, notes, unchecked = _model_retunes(config, designs, t0_ns)
    if unchecked:
        measured = measured[:unchecked[0]]
        if not measured:
            return TrackingCheck((), (), delay, factor, unchecked=unchecked[1])
    if not retunes:
        model = simulate_run(config, min(2, len(measured)), delay=delay)
        loops = [e * 1e3 for e in model.max_error_per_loop(config.period)]
        bounds = tuple(loops[min(k, len(loops) - 1)] for k in range(len(measured)))
    else:
        model = simulate_run(config, len(measured), delay=delay, retunes=retunes)
        loops = [e * 1e3 for e in model.max_error_per_loop(config.period)]
        bounds = tuple(loops[:len(measured)])
        measured = measured[:len(bounds)]
    return TrackingCheck(measured, bounds, delay, factor, tuple(notes),
                         unchecked[1] if unchecked else '')


def _model_retunes(config: RunConfig, designs: Sequence[Design], t0_ns: int) -> tuple[
        list[Retune], list[tuple[int, str]], tuple[int, str] | None]:
    """Return the model's re-designs, the loops they fall in, and the loops left unchecked."""
    ts_ns = int(round(config.ts * 1e9))
    period = config.period
    retunes: list[Retune] = []
    notes: list[tuple[int, str]] = []
    for design in designs:
        assert design.after_stamp_ns is not None
        step = (design.after_stamp_ns - t0_ns) // ts_ns + 1
        loop = int(step * config.ts // period) + 1
        if not math.isclose(design.omega0, config.omega0, rel_tol=1e-9):
            return retunes, notes, (loop - 1, f'from loop {loop} on: the path changed '
                                    f'(omega0 {design.omega0:.6g} rad/s), a segment the model '
                                    'does not follow')
        retunes.append(Retune(step, bank_settings(design.values, design.omega0), design.reset))
        notes.append((loop, design.what))
    return retunes, notes, None
