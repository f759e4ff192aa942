"""
Named parameter sets of the paper.

``paper``
    The parameters the paper states: K = 22.515, T = 0.0056409 s, λ = 10 T, ω0² = 1.677.
``paper-printed``
    The parameters the paper's printed eqs. (9) and (10) actually follow from: the same K and
    ω0², but T = 3.2 / 586.1162704 s ≈ 0.0054597 s (so that the lag pole 3.2/T is the printed
    586.1162704 and the plant-cancelling zero 1/T is the printed 183.161), with λ = 10 T.
    See docs/design.md.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from resonant_ctrl.controller.plant import PAPER_K, PAPER_T

#: ω0² as printed in eq. (9).
PAPER_OMEGA0_SQUARED = 1.677
#: The printed lag pole of eq. (10), ``(2T + 3λ)/(Tλ) = 3.2/T`` for λ = 10 T.
PAPER_PRINTED_LAG_POLE = 586.1162704


@dataclass(frozen=True)
class DesignPreset:
    """Plant and tuning of a named design."""

    K: float
    T: float
    lambda_factor: float
    omega0: float


PRESETS: dict[str, DesignPreset] = {
    'paper': DesignPreset(PAPER_K, PAPER_T, 10.0, math.sqrt(PAPER_OMEGA0_SQUARED)),
    'paper-printed': DesignPreset(PAPER_K, 3.2 / PAPER_PRINTED_LAG_POLE, 10.0,
                                  math.sqrt(PAPER_OMEGA0_SQUARED)),
}
