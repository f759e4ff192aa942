"""Bode plots of a resonant design: C, L = C G, and the sensitivities S and T."""

from __future__ import annotations

import math

import numpy as np

from resonant_ctrl.controller.design import ResonantDesign
from resonant_ctrl.controller.robustness import Robustness


def bode_figure(design: ResonantDesign, figures: Robustness, path: str) -> None:
    """
    Write Bode magnitude and phase plots of C, L, S and T to ``path`` (PNG).

    Ms and Mp are marked at their frequencies.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    plant = design.plant
    w = np.logspace(-2, 5, 4000)
    s = 1j * w
    c = design.frequency_response(s)
    g = plant.frequency_response(s)
    loop = c * g
    sens = 1.0 / (1.0 + loop)
    comp = loop / (1.0 + loop)
    fig, (mag, phase) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for values, label in ((c, 'C'), (loop, 'L = CG'), (sens, 'S'), (comp, 'T')):
        mag.semilogx(w, 20 * np.log10(np.abs(values)), label=label)
        phase.semilogx(w, np.degrees(np.unwrap(np.angle(values))), label=label)
    for peak, name in ((figures.Ms, 'Ms'), (figures.Mp, 'Mp')):
        if math.isfinite(peak.frequency):
            mag.plot(peak.frequency, 20 * math.log10(peak.value), 'ko')
            point = (peak.frequency, 20 * math.log10(peak.value))
            mag.annotate(f'{name} = {peak.value:.3f}', point, textcoords='offset points',
                         xytext=(6, 6))
    mag.axvline(design.omega0, color='grey', linestyle=':', linewidth=1)
    mag.set_ylabel('magnitude [dB]')
    mag.set_ylim(-80, 120)
    mag.grid(True, which='both', alpha=0.3)
    mag.legend()
    mag.set_title(f'Resonant controller, lambda = {design.lam:.4g} s, '
                  f'omega0 = {design.omega0:.4g} rad/s')
    phase.set_ylabel('phase [deg]')
    phase.set_xlabel('frequency [rad/s]')
    phase.grid(True, which='both', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
