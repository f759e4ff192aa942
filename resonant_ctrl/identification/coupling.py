"""
The coupling of a serial arm's joints as inputs of one joint's model (no rclpy).

Each joint's drive is identified on its own (:mod:`resonant_ctrl.identification.fit`), but on an
arm with links the others move it: the rigid-body equation of joint ``j`` is

    sum_k M_jk(q) qddot_k + (Coriolis and centrifugal: products qdot_k qdot_l) + g_j(q) = tau_j,

and ``M_jj(q)`` of a serial chain depends only on the angles of the joints after ``j`` (the
links it carries). :func:`chain_regressors` gives, from the measured angles of all joints, the
inputs whose multiples approximate what the identified ``K / (s (T s + 1))`` with a constant
inertia leaves out:

- ``qdd{k}``: the acceleration of each other joint ``k`` (a constant ``M_jk``);
- ``qd{k}*qd{l}``: the products of the velocities (constant Coriolis coefficients);
- ``d/dt(cos(A) qd{j})``, ``d/dt(sin(A) qd{j})``: the change of the joint's own inertia, with
  ``A`` each combination ``a q_m + b q_n`` (``a``, ``b`` in 0..2) of the angles of the joints
  after it (the terms of ``M_jj`` for revolute joints; ``d/dt`` gives both ``M qddot`` and
  ``Mdot qdot``).

``extended`` adds the first terms of how the rest varies: ``d/dt(cos(q_m) qd{k})`` and
``d/dt(sin(q_m) qd{k})`` for each other joint ``k`` and each ``m`` after both (``M_jk``), and
``cos(q_j) qd{k}*qd{l}``, ``sin(q_j) qd{k}*qd{l}`` (the Coriolis terms of the joint's own angle,
``-1/2 qdot^T dM/dq_j qdot``). :func:`resonant_ctrl.identification.fit.identify_joints` keeps
them for a joint only where they lower its residual clearly (on an arm whose base joint
carries no off-diagonal inertia they are noise there).

Velocities and accelerations are central differences of the measured angles. The
coefficients are nuisance terms: fitted, reported, not used by the design.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ['chain_regressors']


def _derivative(values: NDArray[np.float64], ts: float) -> NDArray[np.float64]:
    """Return the central difference of ``values`` (zero at both ends)."""
    out = np.zeros_like(values)
    out[1:-1] = (values[2:] - values[:-2]) / (2.0 * ts)
    return out


def chain_regressors(positions: ArrayLike, ts: float, joint: int, extended: bool = False
                     ) -> dict[str, NDArray[np.float64]]:
    """
    Return the coupling inputs of joint ``joint`` of a serial arm, by name.

    Parameters
    ----------
    positions
        Measured joint angles [rad], shape ``(n, joints)``, joints from the base out.
    ts
        Sample time [s], > 0.
    joint
        Index of the joint (0 = the first from the base).
    extended
        Whether to add the variation of the off-diagonal inertia and the joint's own Coriolis
        terms (the module's docstring).

    Returns
    -------
    dict[str, numpy.ndarray]
        Each input, shape ``(n,)``: for ``joint`` of ``(n, 3)`` angles, 2 + 6 + 16 (joint 0),
        2 + 6 + 4 (joint 1) or 2 + 6 (the last); ``extended`` adds 8, 18 and 18.

    Raises
    ------
    ValueError
        If ``positions`` is not 2-D, ``joint`` is out of range or ``ts`` is not > 0.

    """
    q = np.asarray(positions, dtype=float)
    if q.ndim != 2:
        raise ValueError(f'positions must have shape (n, joints), got {q.shape}')
    count = q.shape[1]
    if not 0 <= joint < count:
        raise ValueError(f'joint must be in 0..{count - 1}, got {joint!r}')
    if not ts > 0.0:
        raise ValueError(f'ts must be > 0 s, got {ts!r}')
    velocity = np.column_stack([_derivative(q[:, k], ts) for k in range(count)])
    out: dict[str, NDArray[np.float64]] = {}
    for k in range(count):
        if k != joint:
            out[f'qdd{k + 1}'] = _derivative(velocity[:, k], ts)
    for k, m in itertools.combinations_with_replacement(range(count), 2):
        out[f'qd{k + 1}*qd{m + 1}'] = velocity[:, k] * velocity[:, m]
    distal = list(range(joint + 1, count))
    own = velocity[:, joint]
    for factors in itertools.product(range(3), repeat=len(distal)):
        if not any(factors) or len(distal) > 2:
            continue
        angle = sum(f * q[:, m] for f, m in zip(factors, distal))
        text = ' + '.join(f'{f if f > 1 else ""}q{m + 1}' for f, m in zip(factors, distal) if f)
        out[f'd/dt(cos({text}) qd{joint + 1})'] = _derivative(np.cos(angle) * own, ts)
        out[f'd/dt(sin({text}) qd{joint + 1})'] = _derivative(np.sin(angle) * own, ts)
    if not extended:
        return out
    trig = (('cos', np.cos), ('sin', np.sin))
    for k in range(count):
        for m in range(min(joint, k) + 1, count):
            if k != joint:
                for name, f in trig:
                    out[f'd/dt({name}(q{m + 1}) qd{k + 1})'] = _derivative(
                        f(q[:, m]) * velocity[:, k], ts)
    if joint > 0:
        for k, m in itertools.combinations_with_replacement(range(count), 2):
            for name, f in trig:
                out[f'{name}(q{joint + 1}) qd{k + 1}*qd{m + 1}'] = (
                    f(q[:, joint]) * velocity[:, k] * velocity[:, m])
    return out
