"""
Time one 1 ms period of motor_sim's MuJoCo backend (``dynamics: mujoco``), the rigid arm.

    .venv/bin/python bench/mujoco_step.py [--steps 3000] [--repeat 7]

``RigidArmBank.step`` (the default model: aluminium links, 0.5 kg payload, gravity, Coulomb
friction; RK4 at the default 0.25 ms sub-step, so 4 MuJoCo steps per period) is fed the
voltages of a closed-loop run of the default configuration on the same model, from its start
pose, so that the arm moves as in a run (joints reversing, friction switching); best of
``--repeat`` passes over ``--steps`` periods. Floor: ``mujoco.mj_step(model, data, 4)`` alone
on the same model and voltages (the integration without the bank's bookkeeping: clipping, the
load torques, the noise). The same at a 0.1 ms sub-step (10 MuJoCo steps), and for scale the
linear backend's ``MotorBank.step`` (exact ZOH).

Writes ``bench/results/mujoco_step.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from typing import Any, Callable

import benchlib
from benchlib import figure
import mujoco
from resonant_ctrl.config import load_run_config
from resonant_ctrl.loop.closed_loop import simulate
from resonant_ctrl.sim.motor import MotorBank
from resonant_ctrl.sim.rigid_arm import RigidArmBank

TARGET_US = 100.0


def best_us(reset: Callable[[], None], step: Callable[[Any], None], voltages: list,
            repeat: int) -> float:
    """Return the best µs per period over ``repeat`` passes (``reset`` untimed)."""
    clock = time.perf_counter_ns
    best = float('inf')
    for _ in range(repeat):
        reset()
        begin = clock()
        for u in voltages:
            step(u)
        best = min(best, (clock() - begin) * 1e-3 / len(voltages))
    return best


def measure(steps: int, repeat: int) -> dict[str, Any]:
    """Return the µs per period of each case, and the model's facts."""
    config = load_run_config(benchlib.ROOT / 'config' / 'tracking.yaml',
                             {'motor_sim': {'dynamics': 'mujoco'}})
    start = config.start_positions()
    bank = config.motor_bank()
    assert isinstance(bank, RigidArmBank)
    run = simulate(config.ellipse, config.arm, config.bank_settings(), bank, steps, start)
    voltages = [tuple(float(v) for v in row) for row in run.voltages]
    out: dict[str, Any] = {'start': start, 'steps': steps, 'repeat': repeat}
    for label, substep in (('default', bank.body.substep), ('fine', 1e-4)):
        body = dataclasses.replace(config.simulator.rigid, substep=substep)
        rigid = RigidArmBank(bank.drives, config.arm, body)
        model, data = rigid.model, rigid.data
        ctrl = data.ctrl

        def bare(u: Any, model: Any = model, data: Any = data, ctrl: Any = ctrl,
                 count: int = rigid.substeps) -> None:
            ctrl[:] = u
            mujoco.mj_step(model, data, count)

        reset = (lambda rigid=rigid: rigid.reset_joints(start))
        out[label] = {
            'substep_s': substep, 'substeps': rigid.substeps,
            'integrator': 'RK4', 'nv': int(model.nv),
            'bank_us': best_us(reset, rigid.step, voltages, repeat),
            'mj_step_us': best_us(reset, bare, voltages, repeat),
        }
    linear = MotorBank.paper(voltage_limit=24.0)
    out['linear_us'] = best_us(lambda: linear.reset_joints(start), linear.step, voltages, repeat)
    return out


def main(argv: list[str] | None = None) -> int:
    """Print µs per period and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=3000, help='periods per pass')
    parser.add_argument('--repeat', type=int, default=7, help='passes (the best is kept)')
    args = parser.parse_args(argv)
    res = measure(args.steps, args.repeat)
    default, fine = res['default'], res['fine']
    figures = [
        figure(f'RigidArmBank.step, one 1 ms period (RK4, {default["substeps"]} sub-steps of '
               f'{default["substep_s"] * 1e3:g} ms)', default['bank_us'], 'us',
               default['mj_step_us'], target=TARGET_US,
               note=f'best of {args.repeat} passes over {args.steps} periods of a closed-loop '
                    'run (gravity, friction); floor: mujoco.mj_step alone'),
        figure(f'RigidArmBank.step, one 1 ms period (RK4, {fine["substeps"]} sub-steps of '
               f'{fine["substep_s"] * 1e3:g} ms)', fine['bank_us'], 'us', fine['mj_step_us'],
               note='the same at rigid.substep = 0.1 ms; floor: mujoco.mj_step alone'),
        figure('for scale: MotorBank.step (linear, exact ZOH)', res['linear_us'], 'us',
               note='the default dynamics: linear'),
    ]
    benchlib.print_figures('mujoco step', figures)
    benchlib.write_results('mujoco_step', figures, res)
    return 0


if __name__ == '__main__':
    sys.exit(main())
