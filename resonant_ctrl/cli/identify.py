"""
``resonant-ctrl identify BAG``: each joint's motor model and friction from a recorded run.

Example::

    resonant-ctrl identify out/run1
    resonant-ctrl identify out/run1 --json
    resonant-ctrl identify out/run1 --write out/identified.yaml
    resonant-ctrl design --config out/identified.yaml

Per joint: ``K`` and ``T`` of ``K / (s (T s + 1))`` (the motor behind its recorded gear, as the
design takes them; on an arm with links, what the motor sees through them), the Coulomb
friction as the voltage that balances it (the controller's ``friction_voltage``), each with a
95 % confidence interval, and the fit's residual; a quantity the record cannot tell (too
little motion, no velocity reversal) is named with the reason instead of a number. Then the
controller designed from the identified values with the run's λ and ω0, its Ms, and the
worst Ms over the corners of the intervals of K and T: how far the loop's robustness moves
when the true motor is anywhere the identification allows. ``--write`` gives the recorded run
configuration with the identified values as the controller's model (``jointN.design_K``,
``jointN.design_T``, ``jointN.friction_voltage``; the simulated motors, ``jointN.K`` and
``.T``, stay as recorded), for ``--config`` of design, tune, simulate and run.

Exit status: 0 when K and T of every joint were identified, 1 when one was not (named), 2 for a
path that is not a bag or a bag without the joint states and commands.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from pathlib import Path
import sys

import numpy as np

from resonant_ctrl.analysis.experiment import (
    ExperimentRecord, friction_shape_window, identified_document, read_record)
from resonant_ctrl.bag.reader import BagReadError, MissingTopicsError
from resonant_ctrl.identification.fit import (
    FRICTIONS, identify_joints, JointIdentification, LOADS, shared_settings)
from resonant_ctrl.params import JOINTS


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``identify`` subcommand."""
    parser = subparsers.add_parser(
        'identify', help="identify each joint's K, T and friction from a recorded run",
        description='Fit K / (s (T s + 1)) and the Coulomb friction of each joint to the '
                    'voltages and positions of a recorded run; report the intervals and the '
                    'robustness of the design from them.')
    parser.add_argument('bag', type=Path, help='bag directory or .mcap file')
    parser.add_argument('--load', choices=LOADS, default='none',
                        help='fit a load besides the friction: constant (an offset voltage) '
                             'or gravity (offset + cos q + sin q); default none')
    parser.add_argument('--friction', choices=FRICTIONS, default='coulomb',
                        help='the friction model: coulomb (with sticking; default), soft '
                             '(the Coulomb limit reached over a width v_th of qdot + lead '
                             'qddot, as the frictionloss of MuJoCo; gives the lead and widths '
                             'of the friction_shape: linear feedforward) or none')
    parser.add_argument('--no-friction', dest='friction', action='store_const', const='none',
                        help='the same as --friction none')
    parser.add_argument('--coupling', action='store_true',
                        help='the model of each joint also takes the recorded motion of the '
                             'others (accelerations, velocity products, the change of its '
                             'inertia): for an arm with links')
    parser.add_argument('--write', type=Path, default=None, metavar='FILE',
                        help='write the run configuration with the identified values (a '
                             'params file for --config)')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    parser.add_argument('--jobs', type=int, default=None, metavar='N',
                        help='worker processes for the fits, >= 1 (default: the number of '
                             f'cores, {os.cpu_count()} here; 1 = one after the other, in '
                             'this process); the results do not depend on it')
    parser.set_defaults(handler=run)
    return parser


def _design_figures(record: ExperimentRecord,
                    results: tuple[JointIdentification, ...]) -> dict[str, dict[str, float]]:
    """Return per joint Ms of the design from the identified K, T, and its worst over the CIs."""
    if record.config is None:
        return {}
    from resonant_ctrl.controller.design import design_resonant
    from resonant_ctrl.controller.robustness import design_robustness, loop_robustness
    from resonant_ctrl.motor import MotorPlant
    from resonant_ctrl.omega0 import omega0_from_period, resolve_omega0

    values = record.config.values('controller')
    omega0 = resolve_omega0(values['omega0'], omega0_from_period(record.config.period))
    figures = {}
    for joint, result in zip(JOINTS, results):
        if not result.identified:
            continue
        k, t = result.estimates['K'], result.estimates['T']
        design = design_resonant(MotorPlant(K=k.value, T=t.value,
                                            gear_ratio=result.gear_ratio),
                                 values[f'{joint}.lambda'], omega0, values['harmonics'])
        worst = max(loop_robustness(design.num, design.den, np.array([kk]),
                                    np.array([tt, 1.0, 0.0])).Ms.value
                    for kk, tt in itertools.product(k.interval, t.interval))
        figures[joint] = {'lambda': values[f'{joint}.lambda'], 'omega0': omega0,
                          'Ms': design_robustness(design).Ms.value, 'Ms_worst': worst}
    return figures


def run(args: argparse.Namespace) -> int:
    """Identify; print; write; return 0, 1 (a joint not identified) or 2 (not a usable bag)."""
    try:
        record = read_record(args.bag)
    except (BagReadError, MissingTopicsError, ValueError) as error:
        print(f'resonant-ctrl identify: error: {error}', file=sys.stderr)
        return 2
    if args.jobs is not None and args.jobs < 1:
        print(f'resonant-ctrl identify: error: --jobs must be >= 1, got {args.jobs}',
              file=sys.stderr)
        return 2
    window = friction_shape_window(record) if args.friction == 'soft' else None
    results = identify_joints(record.time, record.voltages, record.positions,
                              record.gear_ratios, joints=list(JOINTS),
                              friction=args.friction, load=args.load, coupling=args.coupling,
                              resolutions=list(record.resolutions), shape_window=window,
                              jobs=args.jobs or os.cpu_count() or 1)
    figures = _design_figures(record, results)
    if args.json:
        print(json.dumps({
            'bag': str(args.bag), 'mode': record.mode, 'samples': len(record.time),
            'skipped': record.skipped, 'bridged': record.bridged, 'held': record.held,
            'command_delay_s': record.delay_s,
            'joint_names': list(record.joint_names),
            'joints': {joint: {
                'estimates': {name: {'value': e.value, 'low': e.low, 'high': e.high,
                                     'unit': e.unit} for name, e in r.estimates.items()},
                'not_identified': dict(r.not_identified), 'residual_rms': r.residual_rms,
                'notes': list(r.notes), 'design': figures.get(joint)}
                for joint, r in zip(JOINTS, results)},
            'shared': shared_settings(results)}, indent=1))
    else:
        print(f'{args.bag}: {record.mode}, {len(record.time)} samples'
              + (f' ({record.skipped} left out: not on the longest stretch of the grid)'
                 if record.skipped else '')
              + (f'; {record.bridged} missing states interpolated' if record.bridged else '')
              + (f'; {record.held} missing commands held' if record.held else '')
              + (f'; commands applied from their send time, median {record.delay_s * 1e6:.0f}'
                 ' µs after their state' if record.mode == 'realtime' else '')
              + f', joints {", ".join(record.joint_names)}')
        for joint, result in zip(JOINTS, results):
            print(result.summary())
            if joint in figures:
                f = figures[joint]
                print(f'  design with λ = {f["lambda"]:g} s, ω0 = {f["omega0"]:.5g} rad/s: '
                      f'Ms = {f["Ms"]:.4f}; over the intervals of K and T: Ms <= '
                      f'{f["Ms_worst"]:.4f}')
        shared = shared_settings(results)
        if shared:
            print('feedforward: ' + ', '.join(f'{name} {value:.6g}' if isinstance(value, float)
                                              else f'{name} {value}'
                                              for name, value in shared.items())
                  + " (the joints' mean lead plus one sample)")
    if args.write is not None:
        import yaml
        args.write.parent.mkdir(parents=True, exist_ok=True)
        document = identified_document(record, results)
        args.write.write_text(yaml.safe_dump(document, sort_keys=False))
        if not args.json:
            print(f'wrote {args.write} (use it with --config)')
    missing = [r.joint for r in results if not r.identified]
    if missing:
        print(f'resonant-ctrl identify: K and T not identified for {", ".join(missing)}',
              file=sys.stderr)
        return 1
    return 0
