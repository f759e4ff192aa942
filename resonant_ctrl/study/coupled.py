"""
What limits the accuracy on the rigid arm: harmonics of the load torque and of the joint errors.

``python -m resonant_ctrl.study.coupled [--harmonics H] [--lambda-factor F] [-p NODE:NAME:=V]``
simulates three loops of the default configuration with ``dynamics: mujoco`` (the ``-p``
overrides on top) and prints, over the last loop, the load torque on each motor and the joint
error at ``k omega0`` for ``k = 0..K``, the harmonic that limits each joint's error, and the
tip error each joint's error alone gives (docs/design.md, "The arm as a rigid body"). The
harmonics are :mod:`resonant_ctrl.analysis.spectrum`'s, as ``resonant-ctrl analyze`` computes
them from a bag.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from numpy.typing import NDArray
from resonant_ctrl.analysis.spectrum import steady_spectrum
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.loop.closed_loop import LoopRun
from resonant_ctrl.omega0 import omega0_from_period


def tip_error_by_joint(run: LoopRun, arm: ArmGeometry,
                       since: float = 0.0) -> NDArray[np.float64]:
    """
    Return the largest tip error [m] that each joint's error alone gives, from ``since`` on.

    Joint ``i`` alone: the forward kinematics of the setpoints with joint ``i`` at its
    measured angle, against that of the setpoints.
    """
    rows = run.time >= since
    setpoints, measured = run.setpoints[rows], run.positions[rows]
    reference = arm.forward_many(setpoints)
    out = np.empty(3)
    for joint in range(3):
        mixed = setpoints.copy()
        mixed[:, joint] = measured[:, joint]
        out[joint] = np.linalg.norm(arm.forward_many(mixed) - reference, axis=1).max()
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the harmonics of the load torques and joint errors of the coupled model."""
    from resonant_ctrl.config import default_config
    from resonant_ctrl.config import load_run_config, parse_overrides
    from resonant_ctrl.study.simulation import simulate_run, tuned
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--harmonics', type=int, default=None)
    parser.add_argument('--lambda-factor', type=float, default=None)
    parser.add_argument('--count', type=int, default=9, help='highest harmonic printed')
    parser.add_argument('-p', dest='param', action='append', default=[],
                        metavar='NODE:NAME:=VALUE')
    args = parser.parse_args(argv)
    overrides = parse_overrides(['motor_sim:dynamics:=mujoco'] + args.param)
    config = tuned(load_run_config(default_config(), overrides), args.lambda_factor,
                   harmonics=args.harmonics)
    run = simulate_run(config, 3)
    assert run.load_torques is not None
    period = config.period
    omega0 = omega0_from_period(period)
    spectrum = steady_spectrum(3, omega0, [(3, 2 * period, 3 * period)],
                               ('joint1', 'joint2', 'joint3'), run.time, run.load_torques,
                               run.time, run.setpoints - run.positions, args.count)
    assert spectrum is not None
    loads, errors = spectrum.load_torque_nm, spectrum.joint_error_rad
    print(f'loop 3, omega0 = {omega0:.6f} rad/s; k = 0..{args.count}')
    peaks = np.abs(run.setpoints - run.positions)[run.time >= 2 * period].max(axis=0)
    for joint, limit in enumerate(spectrum.limiting):
        print(f'joint{joint + 1} load [mN m]: '
              + ' '.join(f'{v * 1e3:.3g}' for v in loads[:, joint]))
        print(f'joint{joint + 1} error [µrad]: '
              + ' '.join(f'{v * 1e6:.3g}' for v in errors[:, joint])
              + f'   (max |e| {peaks[joint] * 1e6:.3g}; largest k = {limit.harmonic}, '
              f'{limit.share * 100:.0f} % of its mean square, k <= {args.count} '
              f'{limit.captured * 100:.0f} %)')
    alone = tip_error_by_joint(run, config.arm, 2 * period)
    print('tip error of each joint alone [mm]: ' + ', '.join(f'{v * 1e3:.4g}' for v in alone))
    print(f'tip error [mm]: {run.max_error_per_loop(period)[-1] * 1e3:.5g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
