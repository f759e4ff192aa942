"""
Print the resonant controller against λ-tuned PD and PID baselines (closed loop, no ROS).

    .venv/bin/python bench/baselines.py

The same motors, λ, sample time and voltage limit (:mod:`resonant_ctrl.controller.baseline`):
for each λ / T, the robustness peaks of joint 2's loop (Ms, Mp, Mn; the joints differ only by
the gear, which does not change them) and the tip error of loop 1 and of loops 2 on, with the
peak voltage. The same as ``resonant-ctrl simulate --lambda-factor F [--baseline pd|pid]``.
"""

from resonant_ctrl.cli.run import default_config
from resonant_ctrl.controller import design_resonant, design_robustness, MotorPlant, PAPER_T
from resonant_ctrl.controller.baseline import baseline_robustness, lambda_baseline
from resonant_ctrl.sim.closed_loop import simulate_config


def main() -> None:
    """Print the table."""
    config = str(default_config())
    plant = MotorPlant(T=PAPER_T, gear_ratio=632.0)
    print(f'{"controller":<10} {"λ/T":>4} {"Ms":>6} {"Mp":>6} {"Mn":>6} {"loop 1 [mm]":>12} '
          f'{"loops 2+ [mm]":>14} {"peak |u| [V]":>13}')
    for factor in (10.0, 3.0, 1.5):
        for kind in ('pd', 'pid', None):
            if kind is None:
                figures = design_robustness(design_resonant(plant, factor * PAPER_T, 1.297))
            else:
                figures = baseline_robustness(lambda_baseline(kind, plant, factor * PAPER_T),
                                              plant)
            run, period = simulate_config(config, 3, factor, baseline=kind)
            errors = [e * 1e3 for e in run.max_error_per_loop(period)]
            print(f'{kind or "resonant":<10} {factor:>4g} {figures.Ms.value:>6.3f} '
                  f'{figures.Mp.value:>6.3f} {figures.Mn.value:>6.1f} {errors[0]:>12.4g} '
                  f'{max(errors[1:]):>14.4g} {abs(run.voltages).max():>13.2f}')


if __name__ == '__main__':
    main()
