"""
Analytic resonant-controller design for ``G(s) = K / (s (T s + 1))`` (the paper's eqs. 5-10).

The target complementary sensitivity (eq. 5) is

    T(s) = N(s) / D(s),  N(s) = 1 + η1 s + η2 s² + η3 s³ + η4 s⁴,  D(s) = (λ s + 1)² (T s + 1)⁴

and the controller follows from ``C = T / (G (1 - T))`` (eq. 6). The four η are fixed by
interpolation conditions on ``F(s) = D(s) - N(s)`` (the numerator of ``1 - T``):

- ``F'(0) = 0``: a double zero of ``1 - T`` at ``s = 0``; one cancels the plant's integrator,
  the other leaves the controller's integrator;
- ``F(±iω0) = 0``: ``1 - T`` vanishes at ``±iω0``, so the controller has its resonant pair there;
- ``N(-1/T) = 0``: ``T(s)`` and ``1 - T(s)`` both vanish at the plant pole, which the controller
  cancels.

Then ``F(s) = s² (s² + ω0²) (T s + 1) q(s)`` with ``q`` linear, and

    C(s) = N(s) / (K s (s² + ω0²) q(s))      (eq. 8),  q(s) = T²λ (Tλ s + 2T + 3λ).

Higher harmonics (the paper's outlook) follow the same way: to track ``k ω0`` for
``k = 1..H``, take ``N`` of degree ``M = 2H + 2``, ``D(s) = (λ s + 1)² (T s + 1)^M`` and the
conditions ``F'(0) = 0``, ``F(±i k ω0) = 0`` for every k and ``N(-1/T) = 0``; then
``F = s² Π(s² + k²ω0²) (T s + 1) q(s)``, again with ``q`` linear, and the controller gains one
resonant pair per harmonic. ``H = 1`` is the paper's controller.

For ``H <= 2`` the η are solved in float64 (the paper's design and its first extension, as
they have always been computed). For ``H = 3..5`` the interpolation is solved exactly in
rational arithmetic (:mod:`resonant_ctrl.controller.exact`) and only the results are rounded:
there the partial fractions cancel by up to 14 orders of magnitude, and the controller is
realised as a cascade of second-order sections instead (``discretize``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import TYPE_CHECKING

import numpy as np

from resonant_ctrl.motor import MotorPlant
from resonant_ctrl.validation import require_finite, require_positive

if TYPE_CHECKING:  # python-control is imported where it is used: nodes load faster
    import control as ct

    from resonant_ctrl.controller.exact import ExactDesign

#: Relative size of the polynomial-division remainder above which the design is rejected.
_REMAINDER_TOLERANCE = 1e-9
#: Largest number of resonant pairs the design accepts (see :func:`design_resonant`).
MAX_HARMONICS = 5
#: Largest H whose η are solved, and whose parallel form is realised, in float64.
FLOAT_HARMONICS = 2


@dataclass(frozen=True, init=False)
class Etas:
    """The free parameters η1..η_M of the target ``T(s)`` (eq. 5: M = 4)."""

    values: tuple[float, ...]

    def __init__(self, *values: float) -> None:
        """Keep η1, η2, ... in order."""
        object.__setattr__(self, 'values', tuple(float(v) for v in values))

    @property
    def eta1(self) -> float:
        """Return η1."""
        return self.values[0]

    @property
    def eta2(self) -> float:
        """Return η2."""
        return self.values[1]

    @property
    def eta3(self) -> float:
        """Return η3."""
        return self.values[2]

    @property
    def eta4(self) -> float:
        """Return η4."""
        return self.values[3]

    def numerator(self) -> np.ndarray:
        """Return ``N(s)`` coefficients, highest power first."""
        return np.array(self.values[::-1] + (1.0,))


@dataclass(frozen=True)
class ParallelForm:
    """
    The controller as a sum of three branches (eq. 10).

    ``C(s) = integrator / s + (lag_b1 s + lag_b0) / (s + lag_pole)
    + (res_c1 s + res_c0) / (s² + omega0²)``.
    """

    integrator: float
    lag_b1: float
    lag_b0: float
    lag_pole: float
    res_c1: float
    res_c0: float
    omega0: float
    #: Resonant terms of the higher harmonics, ``(c1, c0, k ω0)`` for k = 2..H.
    harmonics: tuple[tuple[float, float, float], ...] = ()

    def evaluate(self, s: complex | np.ndarray) -> complex | np.ndarray:
        """Evaluate the sum of the branches at complex frequencies ``s``."""
        total = (self.integrator / s + (self.lag_b1 * s + self.lag_b0) / (s + self.lag_pole)
                 + (self.res_c1 * s + self.res_c0) / (s * s + self.omega0 ** 2))
        for c1, c0, w in self.harmonics:
            total = total + (c1 * s + c0) / (s * s + w * w)
        return total


@dataclass(frozen=True)
class ResonantDesign:
    """
    An analytic resonant controller for one joint.

    Attributes
    ----------
    plant
        The motor model the controller was designed for.
    lam
        The tuning time constant λ [s].
    omega0
        The resonant frequency [rad/s].
    etas
        The interpolation solution η1..η4.
    num
        Numerator of ``C(s)``, highest power first (degree 4).
    den
        Denominator of ``C(s)``, highest power first (degree 4), built from its exact factors
        ``K s (s² + ω0²) q(s)``.
    lag_factor
        ``q(s) = (q1, q0)``.
    harmonics
        Number H of resonant pairs, at ``k ω0`` for ``k = 1..H`` (1: the paper).

    """

    plant: MotorPlant
    lam: float
    omega0: float
    etas: Etas
    num: np.ndarray
    den: np.ndarray
    lag_factor: tuple[float, float]
    harmonics: int = 1

    @property
    def frequencies(self) -> tuple[float, ...]:
        """Return the resonant frequencies ``k ω0``, k = 1..H [rad/s]."""
        return tuple(k * self.omega0 for k in range(1, self.harmonics + 1))

    @property
    def lag_pole(self) -> float:
        """Return the magnitude of the real controller pole, ``q0/q1 = (2T + 3λ)/(Tλ)`` [rad/s]."""
        q1, q0 = self.lag_factor
        return q0 / q1

    @property
    def gain(self) -> float:
        """High-frequency gain of the zpk form (eq. 9), ``C(s) → gain`` as ``s → ∞``."""
        return self.num[0] / self.den[0]

    @property
    def zeros(self) -> np.ndarray:
        """Zeros of ``C(s)``, sorted by real part; one is exactly the plant pole ``-1/T``."""
        cubic, _ = np.polydiv(self.num, [self.plant.T, 1.0])
        others = np.roots(cubic)
        zeros = np.concatenate([others, [-1.0 / self.plant.T]])
        return zeros[np.argsort(zeros.real)]

    @property
    def poles(self) -> np.ndarray:
        """Poles of ``C(s)``: exactly ``0``, ``±i k ω0`` and ``-q0/q1``."""
        pairs = [p for w in self.frequencies for p in (1j * w, -1j * w)]
        return np.array([0.0] + pairs + [-self.lag_pole])

    def exact(self) -> ExactDesign:
        """Return the design in exact rational arithmetic (from the float64 inputs)."""
        from resonant_ctrl.controller.exact import exact_design
        return exact_design(self.plant.K, self.plant.T, self.lam, self.omega0, self.harmonics)

    def transfer_function(self) -> ct.TransferFunction:
        """Return ``C(s)`` as a python-control transfer function (eq. 8)."""
        import control as ct
        return ct.tf(self.num, self.den)

    def target_transfer_function(self) -> ct.TransferFunction:
        """Return the target complementary sensitivity ``T(s)`` of eq. (5)."""
        import control as ct
        return ct.tf(self.etas.numerator(), target_denominator(self.plant.T, self.lam))

    def frequency_response(self, s: complex | np.ndarray) -> complex | np.ndarray:
        """Evaluate ``C(s)`` at complex frequencies ``s``."""
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def parallel(self) -> ParallelForm:
        """
        Return the partial-fraction decomposition of eq. (10).

        Residues are evaluated at the exact poles, so the branches carry no root-finding error.
        For ``H >= 3`` they are computed exactly in rational arithmetic and then rounded: they
        reach 1e17 and cancel, so the branches are for display only (the discrete controller
        is a cascade, see :mod:`resonant_ctrl.controller.discretize`).
        """
        if self.harmonics > FLOAT_HARMONICS:
            exact = self.exact()
            integrator_r, residues = exact.residues()
            b1_r, lag_r = exact.lag()
            p_r = exact.lag_pole
            exact_terms = [(float(c1), float(c0), w) for (c1, c0), w in
                           zip(residues, self.frequencies)]
            return ParallelForm(
                integrator=float(integrator_r), lag_b1=float(b1_r),
                lag_b0=float(lag_r + b1_r * p_r), lag_pole=float(p_r),
                res_c1=exact_terms[0][0], res_c0=exact_terms[0][1], omega0=self.omega0,
                harmonics=tuple(exact_terms[1:]))
        q1, q0 = self.lag_factor
        k, p = self.plant.K, self.lag_pole
        ws = self.frequencies
        n = self.num
        integrator = np.polyval(n, 0.0) / (k * math.prod(w * w for w in ws) * q0)
        b1 = self.gain
        lag_residue = np.polyval(n, -p) / (k * (-p) * math.prod(p * p + w * w for w in ws) * q1)
        terms = []
        for index, w in enumerate(ws):
            jw = 1j * w
            others = math.prod(v * v - w * w for j, v in enumerate(ws) if j != index)
            rho = np.polyval(n, jw) / (k * jw * 2.0 * jw * others * (q1 * jw + q0))
            terms.append((float(2.0 * rho.real), float(-2.0 * w * rho.imag), w))
        return ParallelForm(
            integrator=float(integrator),
            lag_b1=float(b1),
            lag_b0=float(lag_residue + b1 * p),
            lag_pole=float(p),
            res_c1=terms[0][0],
            res_c0=terms[0][1],
            omega0=self.omega0,
            harmonics=tuple(terms[1:]),
        )


def target_denominator(t: float, lam: float, harmonics: int = 1) -> np.ndarray:
    """Return ``D(s) = (λ s + 1)² (T s + 1)^(2H+2)``, highest power first (H = 1: eq. 5)."""
    d = np.polymul([lam, 1.0], [lam, 1.0])
    for _ in range(2 * harmonics + 2):
        d = np.polymul(d, [t, 1.0])
    return d


def solve_etas(t: float, lam: float, omega0: float) -> Etas:
    """
    Solve the interpolation conditions for η1..η4.

    The conditions ``F'(0) = 0``, ``F(iω0) = 0`` (real and imaginary parts) and ``N(-1/T) = 0``
    are linear in η. The two conditions at ``iω0`` are divided by ``ω0²`` and ``ω0³`` after the
    ``F'(0)`` condition is subtracted, which keeps the system well conditioned for small ω0.

    Parameters
    ----------
    t
        Plant time constant T [s].
    lam
        Tuning time constant λ [s].
    omega0
        Resonant frequency [rad/s].

    Returns
    -------
    Etas
        The solution.

    """
    d = target_denominator(t, lam)[::-1]  # d[k] multiplies s**k
    w2 = omega0 * omega0
    # Unknowns x = (η1, η2, η3, η4).
    a = np.array([
        [1.0, 0.0, 0.0, 0.0],                       # F'(0) = d1 - η1 = 0
        [0.0, 1.0, 0.0, -w2],                       # Re F(iω0) / ω0²
        [0.0, 0.0, 1.0, 0.0],                       # (Im F(iω0) / ω0 - F'(0)) / ω0²
        [-t ** 3, t ** 2, -t, 1.0],                 # T⁴ N(-1/T) = 0
    ])
    rhs = np.array([
        d[1],
        d[2] - d[4] * w2 + d[6] * w2 * w2,
        d[3] - d[5] * w2,
        -t ** 4,
    ])
    eta = np.linalg.solve(a, rhs)
    return Etas(*eta)


def solve_harmonic_etas(t: float, lam: float, omega0: float, harmonics: int) -> Etas:
    """
    Solve the interpolation conditions for ``H = harmonics`` resonant pairs at ``k ω0``.

    With ``e_j = d_j - η_j`` the conditions at ``i ω_k`` split into an even and an odd
    Vandermonde system in ``ω_k²`` (after dividing out the factors that ``F'(0) = 0`` removes);
    with ``T^(M+2) N(-1/T) = 0`` they form one linear system, solved with its columns scaled by
    the size of the ``d_j``. For ``harmonics = 1`` this is :func:`solve_etas`.
    """
    m = 2 * harmonics + 2
    d = target_denominator(t, lam, harmonics)[::-1]  # d[j] multiplies s**j, j = 0..M+2
    xs = [(k * omega0) ** 2 for k in range(1, harmonics + 1)]
    unknowns = list(range(2, m + 1))  # e_2..e_M; e_1 = 0
    column = {j: i for i, j in enumerate(unknowns)}
    rows, rhs = [], []
    for parity in (0, 1):  # even j = 2m', odd j = 2m' + 1
        for x in xs:
            row = np.zeros(len(unknowns))
            value = 0.0
            for j in range(2 + parity, m + 3):
                if (j - parity) % 2:
                    continue
                power = (j - parity) // 2
                coefficient = (-1) ** power * x ** (power - 1)
                if j <= m:
                    row[column[j]] = coefficient
                else:
                    value -= coefficient * d[j]  # e_j = d_j beyond the degree of N
            rows.append(row)
            rhs.append(value)
    row = np.array([(-1) ** j * t ** (m + 2 - j) for j in unknowns])
    rows.append(row)
    rhs.append(-d[m + 1] * (-1) ** (m + 1) * t - d[m + 2] * (-1) ** (m + 2))
    a, b = np.array(rows), np.array(rhs)
    scale = np.array([abs(d[j]) or 1.0 for j in unknowns])
    e = np.linalg.solve(a * scale, b) * scale
    eta = [d[1]] + [d[j] - e[column[j]] for j in unknowns]
    return Etas(*eta)


def closed_form_etas(t: float, lam: float, omega0: float) -> Etas:
    """
    Return η1..η4 from the closed form, i.e. eq. (7) with its η2 misprint corrected.

    The paper prints ``-2 T² λ² ω0²`` in η2; the interpolation conditions give ``-3 T² λ² ω0²``
    (see docs/design.md).
    """
    w2 = omega0 * omega0
    return Etas(
        2 * lam + 4 * t,
        -2 * t ** 3 * lam * w2 - 3 * t ** 2 * lam ** 2 * w2 + 6 * t ** 2 + 8 * t * lam
        + lam ** 2,
        -2 * t * (t ** 3 * lam * w2 + 2 * t ** 2 * lam ** 2 * w2 - 2 * t ** 2 - 6 * t * lam
                  - 2 * lam ** 2),
        -t ** 4 * lam ** 2 * w2 + t ** 4 + 6 * t ** 3 * lam + 3 * t ** 2 * lam ** 2,
    )


def paper_eq8(plant: MotorPlant, lam: float, omega0: float) -> ct.TransferFunction:
    """Return ``C(s)`` typed in from the paper's closed form, eq. (8), for cross-checks."""
    t, k, w2 = plant.T, plant.K, omega0 * omega0
    cubic = [t * ((1 - lam ** 2 * w2) * t ** 2 + 6 * t * lam + 3 * lam ** 2),
             -2 * t ** 3 * lam * w2 + (3 - 3 * lam ** 2 * w2) * t ** 2 + 6 * t * lam + lam ** 2,
             3 * t + 2 * lam, 1.0]
    num = np.polymul([t, 1.0], cubic)
    den = np.polymul(np.polymul([k * t ** 2 * lam, 0.0], [1.0, 0.0, w2]),
                     [t * lam, 2 * t + 3 * lam])
    import control as ct
    return ct.tf(num, den)


def design_resonant(plant: MotorPlant, lam: float, omega0: float,
                    harmonics: int = 1) -> ResonantDesign:
    """
    Design the resonant controller of the paper for ``plant``, λ and ω0.

    Parameters
    ----------
    plant
        The motor model ``K / (s (T s + 1))``.
    lam
        Tuning time constant λ [s], > 0: the closed loop has a double pole at ``-1/λ``.
    omega0
        Resonant frequency [rad/s], > 0: the fundamental of the reference.
    harmonics
        Number of resonant pairs, at ``k ω0`` for ``k = 1..harmonics`` (1 to
        :data:`MAX_HARMONICS` = 5; 1 is the paper's controller). Beyond 5 the lag pole
        ``q0/q1`` passes 2300 rad/s and the loop sampled at 1 ms loses its margin (see
        docs/design.md).

    Returns
    -------
    ResonantDesign
        The controller, with exact poles at ``0``, ``±i k ω0`` and ``-q0/q1``
        (``-(2T + 3λ)/(Tλ)`` for one harmonic).

    Raises
    ------
    ValueError
        If λ or ω0 are not finite and positive, or the conditions have no consistent solution.

    """
    lam = require_positive('lambda', lam)
    omega0 = require_finite('omega0', omega0)
    if omega0 <= 0.0:
        raise ValueError(
            f'omega0 must be > 0 rad/s, got {omega0!r} (at 0 the resonant pair would merge '
            'with the integrator into a triple pole at s = 0, which this design does not '
            'realise)')
    if isinstance(harmonics, bool) or not isinstance(harmonics, int) or not (
            1 <= harmonics <= MAX_HARMONICS):
        raise ValueError(f'harmonics must be an integer from 1 to {MAX_HARMONICS}, got '
                         f'{harmonics!r}')
    t = plant.T
    if harmonics > FLOAT_HARMONICS:
        return _exact_design(plant, lam, omega0, harmonics)
    etas = (solve_etas(t, lam, omega0) if harmonics == 1
            else solve_harmonic_etas(t, lam, omega0, harmonics))
    n = etas.numerator()
    f = np.polysub(target_denominator(t, lam, harmonics), n)
    resonances = np.array([1.0])
    for k in range(1, harmonics + 1):
        resonances = np.polymul(resonances, [1.0, 0.0, (k * omega0) ** 2])
    known = np.polymul(np.polymul([1.0, 0.0, 0.0], resonances), [t, 1.0])
    q, remainder = np.polydiv(f, known)
    scale = np.max(np.abs(f))
    if np.max(np.abs(remainder)) > _REMAINDER_TOLERANCE * scale or len(q) != 2:
        raise ValueError(
            f'the interpolation conditions are inconsistent for T={t}, lambda={lam}, '
            f'omega0={omega0}: 1 - T(s) does not factor as s²Π(s²+k²ω0²)(Ts+1)q(s)')
    # The two top coefficients of F fix q exactly (the Π factor only adds even powers).
    top = target_denominator(t, lam, harmonics)
    q1 = float(top[0] / t)
    q0 = float((top[1] - q1) / t)
    den = np.polymul(np.polymul([plant.K, 0.0], resonances), [q1, q0])
    return ResonantDesign(plant=plant, lam=lam, omega0=omega0, etas=etas, num=n, den=den,
                          lag_factor=(q1, q0), harmonics=harmonics)


def _exact_design(plant: MotorPlant, lam: float, omega0: float,
                  harmonics: int) -> ResonantDesign:
    """Return the design with η, ``N`` and ``q`` solved exactly and rounded once."""
    from resonant_ctrl.controller.exact import exact_design
    exact = exact_design(plant.K, plant.T, lam, omega0, harmonics)
    etas = Etas(*(float(e) for e in exact.etas))
    q1, q0 = float(exact.q1), float(exact.q0)
    resonances = np.array([1.0])
    for k in range(1, harmonics + 1):
        resonances = np.polymul(resonances, [1.0, 0.0, (k * omega0) ** 2])
    den = np.polymul(np.polymul([plant.K, 0.0], resonances), [q1, q0])
    return ResonantDesign(plant=plant, lam=lam, omega0=omega0, etas=etas,
                          num=etas.numerator(), den=den, lag_factor=(q1, q0),
                          harmonics=harmonics)
