"""
A tip trajectory from a closed path and a speed law (no rclpy).

With the path's arc-length geometry ``p(s)``, ``p'(s)`` (unit tangent), ``p''(s)`` (curvature
vector) and the speed law's ``s(t)``, ``v = ds/dt``, ``dv/dt``: position ``p(s(t))``, velocity
``v p'`` and acceleration ``(dv/dt) p' + v^2 p''``, periodic with the speed law's period.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray
from resonant_ctrl.omega0 import omega0_from_period
from resonant_ctrl.trajectory.ellipse import Ellipse, TipState
from resonant_ctrl.trajectory.paths import Path
from resonant_ctrl.trajectory.speed import SpeedLaw
from resonant_ctrl.validation import require_finite


class PathSamples(NamedTuple):
    """Tip states at many instants; arrays of shape ``t.shape (+ (3,))``."""

    time: NDArray[np.float64]
    """Times [s]."""
    arc_length: NDArray[np.float64]
    """Arc lengths in ``[0, perimeter)`` [m]."""
    phase: NDArray[np.float64]
    """Loop angle ``2 pi arc_length / perimeter`` [rad]."""
    speed: NDArray[np.float64]
    """Tip speed ``ds/dt`` [m/s]."""
    position: NDArray[np.float64]
    """Positions [m], last axis x, y, z."""
    velocity: NDArray[np.float64]
    """Velocities [m/s]."""
    acceleration: NDArray[np.float64]
    """Accelerations [m/s^2]."""


@dataclass(frozen=True)
class PathTrajectory:
    """
    A closed path traced under a speed law.

    Parameters
    ----------
    path
        The curve (:class:`~resonant_ctrl.trajectory.paths.Path`).
    speed_law
        The speed law (:class:`~resonant_ctrl.trajectory.speed.SpeedLaw`); its ``s = 0`` is
        the path's.
    start_arc_length
        Arc length at ``t = 0`` [m], finite (reduced modulo the perimeter).

    Raises
    ------
    ValueError
        If ``path`` or ``speed_law`` lacks the protocol, or ``start_arc_length`` is not finite.

    """

    path: Path
    speed_law: SpeedLaw
    start_arc_length: float = 0.0

    def __post_init__(self) -> None:
        """Validate the fields; precompute the time offset of the start."""
        if not isinstance(self.path, Path):
            raise ValueError(
                'path must have a perimeter and points(s) (a Path such as Circle), '
                f'got {self.path!r}')
        if not isinstance(self.speed_law, SpeedLaw):
            raise ValueError(
                'speed_law must be a SpeedLaw (ConstantSpeed or CosineSpeed), '
                f'got {self.speed_law!r}')
        start = require_finite('start_arc_length', self.start_arc_length)
        perimeter = self.path.perimeter
        start = start % perimeter
        object.__setattr__(self, 'start_arc_length', start)
        offset = float(self.speed_law.time_at(start, perimeter))
        object.__setattr__(self, '_time_offset', offset)

    @property
    def perimeter(self) -> float:
        """Length of one loop [m]."""
        return self.path.perimeter

    @property
    def period(self) -> float:
        """Time of one loop [s]."""
        return self.speed_law.period(self.path.perimeter)

    @property
    def omega0(self) -> float:
        """Fundamental angular frequency ``2 pi / period`` [rad/s]."""
        return omega0_from_period(self.period)

    def sample(self, t: ArrayLike) -> PathSamples:
        """
        Evaluate the trajectory at many times at once.

        Parameters
        ----------
        t
            Time(s) [s], any shape.

        Returns
        -------
        PathSamples
            Arc length, loop angle, speed, position, velocity and acceleration; vector fields
            have shape ``t.shape + (3,)``.

        """
        time = np.asarray(t, dtype=float)
        perimeter = self.path.perimeter
        offset: float = getattr(self, '_time_offset')
        motion = self.speed_law.motion(time + offset, perimeter)
        geometry = self.path.points(motion.arc_length)
        arc = geometry.arc_length
        v = motion.speed[..., None]
        velocity = v * geometry.tangent
        acceleration = motion.acceleration[..., None] * geometry.tangent \
            + v * v * geometry.curvature
        return PathSamples(time, arc, math.tau * arc / perimeter, motion.speed,
                           geometry.position, velocity, acceleration)

    def state(self, t: float, previous: TipState | None = None) -> TipState:
        """
        Evaluate the trajectory at one time in float math (the 1 kHz path), as a TipState.

        The speed law's :meth:`~resonant_ctrl.trajectory.speed.SpeedLaw.motion_at` and the
        path's :meth:`~resonant_ctrl.trajectory.paths.Path.point` (for the plane ellipse, the
        lemniscate and the Lissajous curve: the Chebyshev tables and one Newton step of
        :mod:`~resonant_ctrl.trajectory.arc_table`); it agrees with :meth:`sample` to about
        1e-16 of the perimeter in position. A few microseconds, whatever ``previous`` is.

        Parameters
        ----------
        t
            Time [s].
        previous
            Accepted for compatibility with ``Ellipse.state``; unused: the state depends on
            ``t`` alone (so a graph and a simulation of the same path agree bit for bit).

        Returns
        -------
        TipState
            The state at ``t``; ``phase`` is the loop angle ``2 pi arc_length / perimeter``.

        """
        t = float(t)
        perimeter = self.path.perimeter
        s, v, dv = self.speed_law.motion_at(t + getattr(self, '_time_offset'), perimeter)
        point = self.path.point(s)
        tx, ty, tz = point.tangent
        kx, ky, kz = point.curvature
        v2 = v * v
        return TipState(
            t, point.arc_length, math.tau * point.arc_length / perimeter, point.position,
            (v * tx, v * ty, v * tz), (dv * tx + v2 * kx, dv * ty + v2 * ky, dv * tz + v2 * kz))


#: What a run configuration builds (:func:`resonant_ctrl.config.factories.trajectory_from`):
#: both give ``period``, ``omega0``, ``state(t, previous)`` (float math, the 1 kHz path) and
#: ``sample(t)`` (vectorised; ``.position``, ``.velocity``, ``.acceleration``).
RunTrajectory = Union[Ellipse, PathTrajectory]
