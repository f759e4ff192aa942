"""
``resonant-ctrl design``: the analytic controller, its robustness and its discrete realisation.

By default the design is joint1's of the run configuration (config/tracking.yaml or
``--config``): its motor, λ, ω0 (the ellipse's unless the controller fixes it), harmonics,
sample time and method, as the controller node designs it; ``--preset`` starts from a
named parameter set of the paper instead, and every option overrides.

Examples::

    resonant-ctrl design --lambda-factor 10
    resonant-ctrl design --joint joint2 --config my_run.yaml
    resonant-ctrl design --preset paper-printed --json
    resonant-ctrl design --K 22.515 --T 0.0056409 --lambda 0.05 --period 4.8442 --plot bode.png
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from resonant_ctrl.controller import (
    default_tracking_gain, design_resonant, design_robustness, DiscreteResonant, discretize,
    METHODS, MotorPlant, ResonantDesign, Robustness)
from resonant_ctrl.controller.presets import PRESETS
from resonant_ctrl.omega0 import omega0_from_period, period_from_omega0
from resonant_ctrl.params import JOINTS


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``design`` subcommand."""
    parser = subparsers.add_parser(
        'design', help='design the resonant controller and print its robustness figures',
        description='Design the resonant controller C(s) of Mandic et al. for '
                    'G(s) = K/(s(Ts+1)), print C(s) in zpk and parallel form, Ms/Mp/Mn and '
                    'the discrete sections.')
    parser.add_argument('--config', type=Path, default=None,
                        help='the run configuration the defaults come from (default: '
                             'config/tracking.yaml)')
    parser.add_argument('--joint', choices=JOINTS, default=JOINTS[0],
                        help='the joint of the configuration to design (default joint1)')
    parser.add_argument('--preset', choices=sorted(PRESETS),
                        help='start from a named parameter set instead of the configuration '
                             '(paper: the stated parameters, omega0 = sqrt(1.677); '
                             'paper-printed: the ones eqs. 9-10 follow from); other options '
                             'override it')
    parser.add_argument('--K', type=float, help="plant gain K [rad/(V s)] (default: the joint's)")
    parser.add_argument('--T', type=float,
                        help="plant time constant T [s] (default: the joint's)")
    tuning = parser.add_mutually_exclusive_group()
    tuning.add_argument('--lambda', dest='lam', type=float, help='tuning time constant [s]')
    tuning.add_argument('--lambda-factor', type=float,
                        help="lambda = factor * T (default: the joint's lambda; 10 T in "
                             'config/tracking.yaml, the paper)')
    frequency = parser.add_mutually_exclusive_group()
    frequency.add_argument('--omega0', type=float,
                           help="resonant frequency [rad/s] (default: the run's, the ellipse's "
                                "2π/period unless the controller's omega0 is set)")
    frequency.add_argument('--period', type=float, help='reference period [s]: omega0 = 2π/period')
    parser.add_argument('--harmonics', type=int, default=None,
                        help='resonant pairs at k*omega0, k = 1..N, N from 1 to 5 (default: '
                             "the run's, 1 in config/tracking.yaml, the paper; 2 also rejects "
                             'the second harmonic; from 3 on the controller is a cascade)')
    parser.add_argument('--ts', type=float, default=None,
                        help="sample time [s] (default: the run's, 0.001)")
    parser.add_argument('--method', choices=METHODS, default=None,
                        help="discretisation method (default: the run's, tustin_prewarp)")
    parser.add_argument('--voltage-limit', type=float, default=None,
                        help='motor voltage limit [V] for the anti-windup figures')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', metavar='FILE.png',
                        help='write Bode plots of C, L, S and T with Ms and Mp marked')
    parser.set_defaults(handler=run)
    return parser


@dataclass(frozen=True)
class _Choice:
    plant: MotorPlant
    lam: float
    omega0: float
    harmonics: int
    ts: float
    method: str


def _resolve(args: argparse.Namespace) -> _Choice:
    """Return the design to make: the run's joint, or a preset, with the options on top."""
    from resonant_ctrl.config import default_config
    from resonant_ctrl.config import load_run_config, RunConfig
    path = args.config or default_config()
    # Without a params file found, the parameters' defaults (those of config/tracking.yaml).
    run = (load_run_config(path) if args.config or path.is_file()
           else RunConfig.from_layers([]))
    index = JOINTS.index(args.joint)
    if args.preset:
        preset = PRESETS[args.preset]
        base, factor, omega0 = preset.plant, preset.lambda_factor, preset.omega0
        lam = factor * base.T
    else:
        base = run.controller_plants[index]
        lam, omega0 = run.controller.lambdas[index], run.omega0
        factor = lam / base.T
    # The design is on the motor side: N = 1.
    plant = MotorPlant(K=base.K if args.K is None else args.K,
                       T=base.T if args.T is None else args.T)
    if args.lam is not None:
        lam = args.lam
    else:
        factor = args.lambda_factor if args.lambda_factor is not None else factor
        if not math.isfinite(factor) or factor <= 0:
            raise ValueError(f'--lambda-factor must be a finite number > 0, got {factor!r}')
        lam = factor * plant.T
    if args.period is not None:
        omega0 = omega0_from_period(args.period)
    elif args.omega0 is not None:
        omega0 = args.omega0
    return _Choice(plant, lam, omega0,
                   args.harmonics if args.harmonics is not None else run.controller.harmonics,
                   args.ts if args.ts is not None else run.ts,
                   args.method if args.method is not None else run.controller.method)


def _pairs(values: np.ndarray) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def report(design: ResonantDesign, figures: Robustness, discrete: DiscreteResonant,
           voltage_limit: float | None) -> dict[str, Any]:
    """Return the design as the JSON-ready dictionary that ``--json`` prints."""
    pf = design.parallel()

    def frequency(peak: Any) -> float | None:
        return None if math.isinf(peak.frequency) else peak.frequency

    names = ['integrator', 'lag', 'resonant'] + [
        f'harmonic{k}' for k in range(2, design.harmonics + 1)]
    sections = {
        name: {'b': [s.b0, s.b1, s.b2], 'a': [1.0, s.a1, s.a2]}
        for name, s in zip(names, discrete.sections)
    }
    result: dict[str, Any] = {
        'plant': {'K': design.plant.K, 'T': design.plant.T},
        'lambda': design.lam,
        'omega0': design.omega0,
        'etas': list(design.etas.values),
        'zeros': _pairs(design.zeros),
        'poles': _pairs(design.poles),
        'gain': design.gain,
        'partial_fractions': {
            'integrator': pf.integrator,
            'lag': {'num': [pf.lag_b1, pf.lag_b0], 'den': [1.0, pf.lag_pole]},
            'resonant': {'num': [pf.res_c1, pf.res_c0], 'den': [1.0, 0.0, pf.omega0 ** 2]},
            'harmonics': [{'num': [c1, c0], 'den': [1.0, 0.0, w * w]}
                          for c1, c0, w in pf.harmonics],
        },
        'Ms': figures.Ms.value, 'Ms_frequency': frequency(figures.Ms),
        'Mp': figures.Mp.value, 'Mp_frequency': frequency(figures.Mp),
        'Mn': figures.Mn.value, 'Mn_frequency': frequency(figures.Mn),
        'discrete': {
            'method': discrete.method,
            'structure': discrete.structure,
            'ts': discrete.ts,
            'poles': _pairs(discrete.poles()),
            'sections': sections,
        },
    }
    if voltage_limit is not None:
        result['discrete']['voltage_limit'] = voltage_limit
        result['discrete']['back_calculation_gain'] = default_tracking_gain(discrete)
    return result


def _factor(root: complex) -> str:
    if abs(root.imag) < 1e-12 * max(1.0, abs(root)):
        re = root.real
        if re == 0.0:
            return 's'
        return f'(s {"+" if re < 0 else "-"} {abs(re):.6g})'
    if abs(root.real) < 1e-12 * abs(root):
        return f'(s² + {abs(root) ** 2:.6g})'
    sign = '+' if root.real < 0 else '-'
    return f'(s² {sign} {abs(2 * root.real):.6g} s + {abs(root) ** 2:.6g})'


def _product(roots: np.ndarray) -> str:
    factors = []
    for root in roots:
        if root.imag < -1e-12 * max(1.0, abs(root)):
            continue  # the conjugate of a pair already written
        factors.append(_factor(complex(root)))
    return ''.join(factors) or '1'


def format_human(data: dict[str, Any], design: ResonantDesign) -> str:
    """Return the human-readable design report."""
    pf = data['partial_fractions']
    d = data['discrete']
    t = design.plant.T
    lines = [
        f'Plant      G(s) = {design.plant.K:.6g} / (s ({t:.6g} s + 1))',
        f'Tuning     lambda = {design.lam:.6g} s ({design.lam / t:.4g} T), '
        f'omega0 = {design.omega0:.6g} rad/s (omega0² = {design.omega0 ** 2:.6g}, '
        f'period {period_from_omega0(design.omega0):.6g} s), harmonics {design.harmonics}',
        'etas       ' + ', '.join(f'{e:.6g}' for e in data['etas']),
        '',
        'C(s), zpk form (eq. 9)',
        f'  {data["gain"]:.5g} {_product(design.zeros)} / '
        f'({_product(design.poles)})',
        '',
        'C(s), parallel form (eq. 10)',
        f'  {pf["integrator"]:.7g}/s + ({pf["lag"]["num"][0]:.5g} s + {pf["lag"]["num"][1]:.7g})'
        f'/(s + {pf["lag"]["den"][1]:.10g}) + ({pf["resonant"]["num"][0]:.7g} s + '
        f'{pf["resonant"]["num"][1]:.7g})/(s² + {pf["resonant"]["den"][2]:.6g})'
        + ''.join(f' + ({h["num"][0]:.7g} s + {h["num"][1]:.7g})/(s² + {h["den"][2]:.6g})'
                  for h in pf['harmonics']),
        '',
        'Robustness',
        f'  Ms = {data["Ms"]:.4f} at {data["Ms_frequency"]:.4g} rad/s   (max |S|, paper 1.36)',
        f'  Mp = {data["Mp"]:.4f} at {data["Mp_frequency"]:.4g} rad/s   (max |T|, paper 1.48)',
        f'  Mn = {data["Mn"]:.4f} '
        + (f'at {data["Mn_frequency"]:.4g} rad/s' if data['Mn_frequency'] else 'as omega -> inf')
        + '   (max |C S|)',
        '',
        f'Discrete   {d["method"]}, Ts = {d["ts"]:.6g} s; sections '
        '(b0 + b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2)',
    ]
    if d['structure'] == 'cascade':
        chain = [name for name in d['sections'] if name != 'lag']
        lines.append('  cascade: C(z) = lag + ' + ' · '.join(chain)
                     + ' (the parallel branches above cancel; they are not run)')
    for name, section in d['sections'].items():
        b, a = section['b'], section['a']
        lines.append(f'  {name:<11} b = [{b[0]:.17g}, {b[1]:.17g}, {b[2]:.17g}]')
        lines.append(f'  {"":<11} a = [1, {a[1]:.17g}, {a[2]:.17g}]')
    poles = ', '.join(f'{abs(complex(*p)):.15g}∠{math.atan2(p[1], p[0]):.10g}'
                      for p in d['poles'])
    lines.append(f'  poles |z|∠angle: {poles}')
    if 'voltage_limit' in d:
        lines.append(f'  voltage limit ±{d["voltage_limit"]:g} V, back-calculation gain '
                     f'{d["back_calculation_gain"]:.4g} rad/V')
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``resonant-ctrl design``; exit code 2 on invalid parameters."""
    try:
        choice = _resolve(args)
        design = design_resonant(choice.plant, choice.lam, choice.omega0, choice.harmonics)
        discrete = discretize(design, choice.ts, choice.method)
        if args.voltage_limit is not None and not (math.isfinite(args.voltage_limit)
                                                   and args.voltage_limit > 0):
            raise ValueError(f'--voltage-limit must be a finite number > 0 [V], got '
                             f'{args.voltage_limit!r}')
    except ValueError as error:
        print(f'resonant-ctrl design: error: {error}', file=sys.stderr)
        return 2
    figures = design_robustness(design)
    data = report(design, figures, discrete, args.voltage_limit)
    if args.plot:
        from resonant_ctrl.controller.plots import bode_figure
        bode_figure(design, figures, args.plot)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(format_human(data, design))
        if args.plot:
            print(f'\nBode plots written to {args.plot}')
    return 0
