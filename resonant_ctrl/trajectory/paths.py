"""
Closed tip paths parametrised by arc length, in any plane (no rclpy).

Every path is a closed plane curve ``q(s) = (u(s), w(s))`` of perimeter ``L`` in a local frame,
placed in the base frame as ``p(s) = center + u(s) e1 + w(s) e2``. The in-plane axes follow from
the plane's unit ``normal`` and the ``rotation`` about it: ``(e1, e2) = R (cos rotation,
sin rotation, 0), R (-sin rotation, cos rotation, 0)`` with ``R`` the smallest rotation taking
+z to ``normal`` (the half turn about x for ``normal = -z``). With ``normal = (0, 0, 1)`` the
rotation is the yaw of :class:`~resonant_ctrl.trajectory.ellipse.Ellipse`.

A path gives, at arc length(s) ``s`` (reduced modulo the perimeter), the position ``p(s)``, the
unit tangent ``p'(s)`` and the curvature vector ``p''(s)`` (:class:`PathPoints`).

Arc length is in closed form for :class:`Circle` and :class:`RoundedRectangle`, through the
incomplete elliptic integral of :class:`~resonant_ctrl.trajectory.ellipse.Ellipse` for
:class:`PlaneEllipse`, and numerical for :class:`Lemniscate` and :class:`Lissajous12`: a table
of ``s`` over panels of the curve parameter (64 equal ones, each halved until its 16-point
Gauss-Legendre sum agrees with that over its halves to 1e-16 of the perimeter), inverted by
Newton's method clipped to one panel, with ``s`` inside a panel again by 16-point
Gauss-Legendre. Measured against SciPy's adaptive quadrature (tolerance 1e-15) the arc length
agrees to below 1.1e-15 of the perimeter, also near the cusp-like turns of a Lissajous curve
with ``|cos phase| = 0.05`` or ``a / b = 1 / 30``; the lemniscate's perimeter matches its closed
form ``2 varpi a`` to 4e-16 (test/unit/trajectory/test_paths.py asserts 1e-13).

:meth:`~_Placed.point` is the same geometry at one arc length in float math, the 1 kHz path of
the trajectory node: closed form for the circle and the rounded rectangle; for the plane
ellipse, the lemniscate and the Lissajous curve the Chebyshev tables of
:mod:`~resonant_ctrl.trajectory.arc_table` and one Newton step (a few microseconds; within
2e-15 m of :meth:`points` in position, test/unit/trajectory/test_fast_state.py).
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
import math
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from resonant_ctrl.trajectory.arc_table import ArcLengthTable
from resonant_ctrl.trajectory.ellipse import Ellipse
from resonant_ctrl.validation import require_finite


_PANELS = 64
"""Panels of the arc-length table of the numerically parametrised curves."""
_MAX_REFINEMENTS = 20
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(16)
_NEWTON_ITERATIONS = 8


class PathPoints(NamedTuple):
    """Geometry at arc length(s) ``s``; arrays of shape ``s.shape + (3,)`` (``arc_length``: s)."""

    arc_length: NDArray[np.float64]
    """Arc lengths reduced to ``[0, perimeter)`` [m]."""
    position: NDArray[np.float64]
    """Positions ``p(s)`` in the base frame [m]."""
    tangent: NDArray[np.float64]
    """Unit tangents ``dp/ds``."""
    curvature: NDArray[np.float64]
    """Curvature vectors ``d^2p/ds^2`` [1/m] (normal to the tangent, norm = curvature)."""


Vector = tuple[float, float, float]


class PathPoint(NamedTuple):
    """Geometry at one arc length, as plain floats (the 1 kHz scalar path)."""

    arc_length: float
    """Arc length reduced to ``[0, perimeter)`` [m]."""
    position: Vector
    """Position ``p(s)`` in the base frame [m]."""
    tangent: Vector
    """Unit tangent ``dp/ds``."""
    curvature: Vector
    """Curvature vector ``d^2p/ds^2`` [1/m]."""


@runtime_checkable
class Path(Protocol):
    """A closed curve parametrised by arc length."""

    @property
    def perimeter(self) -> float:
        """Length of one loop [m]."""
        ...

    def points(self, s: ArrayLike) -> PathPoints:
        """Position, unit tangent and curvature vector at arc length(s) ``s`` [m]."""
        ...

    def point(self, s: float) -> PathPoint:
        """Return the same at one arc length, in float math."""
        ...


def _plane_axes(center: Any, normal: Any,
                rotation: float) -> tuple[tuple[float, float, float],
                                          tuple[float, float, float], float,
                                          NDArray[np.float64]]:
    """Validate the placement fields; return centre, unit normal, rotation and the 3x3 frame."""
    centre = _vector('center', center, '(x, y, z)')
    raw = _vector('normal', normal, '(nx, ny, nz)')
    length = math.sqrt(sum(value * value for value in raw))
    if length < 1e-9:
        raise ValueError(f'normal must be a non-zero vector (nx, ny, nz), got {normal!r}')
    n = np.asarray(raw) / length
    rotation = require_finite('rotation', rotation)
    # Smallest rotation taking +z to n (Rodrigues), or the half turn about x for n = -z.
    if n[2] < -1.0 + 1e-15:
        turn = np.diag([1.0, -1.0, -1.0])
    else:
        k = np.array([-n[1], n[0], 0.0])
        cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        turn = np.eye(3) + cross + cross @ cross / (1.0 + n[2])
    c, s = math.cos(rotation), math.sin(rotation)
    frame = turn @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    unit = (float(n[0]), float(n[1]), float(n[2]))
    return centre, unit, rotation, frame


def _vector(name: str, value: Any, shape: str) -> tuple[float, float, float]:
    try:
        items = tuple(value)
    except TypeError:
        raise ValueError(f'{name} must be three finite numbers {shape}, got {value!r}') from None
    if len(items) != 3:
        raise ValueError(f'{name} must be three finite numbers {shape}, got {value!r}')
    x, y, z = (require_finite(f'{name}[{index}]', item) for index, item in enumerate(items))
    return x, y, z


def _positive(name: str, value: float, what: str) -> float:
    number = require_finite(name, value)
    if number <= 0.0:
        raise ValueError(f'{name} ({what}) must be > 0 m, got {value!r}')
    return number


class _Placed:
    """Shared placement in the base frame; the subclasses set ``_frame`` and ``_origin``."""

    _frame: NDArray[np.float64]
    _origin: NDArray[np.float64]
    _perimeter: float

    @property
    def perimeter(self) -> float:
        """Length of one loop [m]."""
        return self._perimeter

    def _place(self, s: NDArray[np.float64], q: NDArray[np.float64], dq: NDArray[np.float64],
               ddq: NDArray[np.float64]) -> PathPoints:
        # q, dq, ddq: local (u, w) with shape s.shape + (2,).
        axes = self._frame[:, :2].T
        return PathPoints(s, self._origin + q @ axes, dq @ axes, ddq @ axes)

    def _setup_placement(self, center: Any, normal: Any, rotation: float) -> None:
        centre, unit, rotation, frame = _plane_axes(center, normal, rotation)
        object.__setattr__(self, 'center', centre)
        object.__setattr__(self, 'normal', unit)
        object.__setattr__(self, 'rotation', rotation)
        object.__setattr__(self, '_frame', frame)
        object.__setattr__(self, '_origin', np.asarray(centre))
        # The in-plane axes as floats, for the scalar path.
        object.__setattr__(self, '_axes', tuple(float(x) for x in frame[:, :2].T.ravel()))

    def point(self, s: float) -> PathPoint:
        """
        Position, unit tangent and curvature vector at one arc length ``s`` [m], float math.

        Agrees with :meth:`points` to rounding (the numerical paths: to about 1e-16 of the
        perimeter, :mod:`~resonant_ctrl.trajectory.arc_table`).
        """
        perimeter = self._perimeter
        arc = float(s) % perimeter
        if arc >= perimeter:  # a tiny negative s rounds up to the perimeter
            arc = 0.0
        return self._place_scalar(arc, *self._local(arc))

    def _local(self, arc: float) -> tuple[float, float, float, float, float, float]:
        """Local ``(u, w)``, unit tangent and curvature vector at one reduced arc length."""
        points: PathPoints = getattr(self, 'points')(arc)  # fallback: the paths have their own
        axes = self._frame[:, :2]
        q = (points.position - self._origin) @ axes
        t = points.tangent @ axes
        k = points.curvature @ axes
        return (float(q[0]), float(q[1]), float(t[0]), float(t[1]), float(k[0]), float(k[1]))

    def _place_scalar(self, arc: float, u: float, w: float, tu: float, tw: float, ku: float,
                      kw: float) -> PathPoint:
        ux, uy, uz, wx, wy, wz = getattr(self, '_axes')
        cx, cy, cz = getattr(self, 'center')
        return PathPoint(
            arc, (cx + u * ux + w * wx, cy + u * uy + w * wy, cz + u * uz + w * wz),
            (tu * ux + tw * wx, tu * uy + tw * wy, tu * uz + tw * wz),
            (ku * ux + kw * wx, ku * uy + kw * wy, ku * uz + kw * wz))

    def _reduce(self, s: ArrayLike) -> NDArray[np.float64]:
        return np.mod(np.asarray(s, dtype=float), self._perimeter)


@dataclass(frozen=True)
class Circle(_Placed):
    """
    Circle of ``radius`` about ``center``; ``s = 0`` on the local +u axis, counter-clockwise.

    Parameters
    ----------
    radius
        Radius [m], finite, ``> 0``.
    center
        Centre ``(x, y, z)`` in the base frame [m].
    normal
        Plane normal, any non-zero finite vector (normalised); the loop turns about it.
    rotation
        Angle of the local +u axis about the normal [rad].

    Raises
    ------
    ValueError
        If a field is non-finite or out of its range; the message names the field.

    """

    radius: float = 0.1
    center: tuple[float, float, float] = (0.0, 0.5, 0.2)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    rotation: float = 0.0

    def __post_init__(self) -> None:
        """Validate the fields."""
        object.__setattr__(self, 'radius', _positive('radius', self.radius, 'circle radius'))
        self._setup_placement(self.center, self.normal, self.rotation)
        object.__setattr__(self, '_perimeter', math.tau * self.radius)

    def points(self, s: ArrayLike) -> PathPoints:
        """Position, unit tangent and curvature vector at arc length(s) ``s`` [m] (exact)."""
        arc = self._reduce(s)
        r = self.radius
        angle = arc / r
        c, sn = np.cos(angle), np.sin(angle)
        return self._place(arc, np.stack((r * c, r * sn), -1), np.stack((-sn, c), -1),
                           np.stack((-c / r, -sn / r), -1))

    def _local(self, arc: float) -> tuple[float, float, float, float, float, float]:
        r = self.radius
        angle = arc / r
        c, sn = math.cos(angle), math.sin(angle)
        return r * c, r * sn, -sn, c, -c / r, -sn / r


@dataclass(frozen=True)
class PlaneEllipse(_Placed):
    """
    Ellipse in any plane, by the exact arc length of :class:`Ellipse`.

    ``s = 0`` is the +a end of the major axis (the local +u axis); the loop runs
    counter-clockwise about the normal. With ``normal = (0, 0, 1)`` and ``rotation = yaw``
    it is the curve of ``Ellipse(a, b, center, yaw)``.

    Parameters
    ----------
    a
        Semi-major axis [m], finite, ``a >= b``.
    b
        Semi-minor axis [m], finite, ``b > 0``.
    center, normal, rotation
        Placement, as for :class:`Circle`.

    Raises
    ------
    ValueError
        If a field is non-finite or out of its range; the message names the field.

    """

    a: float = 0.2
    b: float = 0.1
    center: tuple[float, float, float] = (0.0, 0.5, 0.2)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    rotation: float = 0.0

    def __post_init__(self) -> None:
        """Validate the fields; the arc-length inversion is that of a unit-speed Ellipse."""
        plane = Ellipse(a=self.a, b=self.b, center=(0.0, 0.0, 0.0), speed=1.0)
        object.__setattr__(self, 'a', plane.a)
        object.__setattr__(self, 'b', plane.b)
        self._setup_placement(self.center, self.normal, self.rotation)
        object.__setattr__(self, '_ellipse', plane)
        object.__setattr__(self, '_perimeter', plane.perimeter)
        a, b = self.a, self.b
        object.__setattr__(self, '_arc_table', ArcLengthTable(
            np.linspace(0.0, math.tau, 17),
            lambda phi: np.asarray(plane.arc_length(phi), dtype=float),
            lambda s: np.asarray(plane.phase_at_arc_length(s), dtype=float),
            lambda phi: np.hypot(a * np.sin(phi), b * np.cos(phi)), plane.perimeter))

    def points(self, s: ArrayLike) -> PathPoints:
        """Position, unit tangent and curvature vector at arc length(s) ``s`` [m]."""
        arc = self._reduce(s)
        ellipse: Ellipse = getattr(self, '_ellipse')
        phi = np.asarray(ellipse.phase_at_arc_length(arc), dtype=float)
        a, b = self.a, self.b
        c, sn = np.cos(phi), np.sin(phi)
        d1 = np.stack((-a * sn, b * c), -1)
        d2 = np.stack((-a * c, -b * sn), -1)
        return self._place(arc, np.stack((a * c, b * sn), -1), *_unit_speed(d1, d2))

    def _speed_scalar(self, phi: float) -> float:
        a, b = self.a, self.b
        sn, c = math.sin(phi), math.cos(phi)
        return math.sqrt(a * a * sn * sn + b * b * c * c)

    def _local(self, arc: float) -> tuple[float, float, float, float, float, float]:
        table: ArcLengthTable = getattr(self, '_arc_table')
        phi = table.parameter(arc, self._speed_scalar)
        a, b = self.a, self.b
        c, sn = math.cos(phi), math.sin(phi)
        return (a * c, b * sn) + _unit_speed_scalar(-a * sn, b * c, -a * c, -b * sn)


def _unit_speed_scalar(du: float, dw: float, ddu: float,
                       ddw: float) -> tuple[float, float, float, float]:
    """:func:`_unit_speed` at one point: unit tangent and curvature vector (u, w)."""
    speed2 = du * du + dw * dw
    along = du * ddu + dw * ddw
    norm = math.sqrt(speed2)
    square = speed2 * speed2
    return (du / norm, dw / norm, (ddu * speed2 - along * du) / square,
            (ddw * speed2 - along * dw) / square)


def _unit_speed(d1: NDArray[np.float64],
                d2: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """From d q/d t and d^2 q/d t^2 to the unit tangent and the curvature vector."""
    speed2 = np.einsum('...i,...i->...', d1, d1)[..., None]
    along = np.einsum('...i,...i->...', d1, d2)[..., None]
    return d1 / np.sqrt(speed2), (d2 * speed2 - along * d1) / (speed2 * speed2)


@dataclass(frozen=True)
class RoundedRectangle(_Placed):
    """
    Rectangle with quarter-circle corners: its curvature jumps between 0 and ``1/corner_radius``.

    ``s = 0`` is the middle of the +u edge; the loop runs counter-clockwise about the normal.
    Position and tangent are continuous everywhere, the curvature vector is not.

    Parameters
    ----------
    length
        Overall extent along the local u axis [m], finite, ``> 0``.
    width
        Overall extent along the local w axis [m], finite, ``> 0``.
    corner_radius
        Radius of the corners [m], ``0 < corner_radius <= min(length, width) / 2``.
    center, normal, rotation
        Placement, as for :class:`Circle`.

    Raises
    ------
    ValueError
        If a field is non-finite or out of its range; the message names the field.

    """

    length: float = 0.3
    width: float = 0.2
    corner_radius: float = 0.05
    center: tuple[float, float, float] = (0.0, 0.5, 0.2)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    rotation: float = 0.0

    def __post_init__(self) -> None:
        """Validate the fields and lay out the eight segments."""
        length = _positive('length', self.length, 'extent along u')
        width = _positive('width', self.width, 'extent along w')
        radius = _positive('corner_radius', self.corner_radius, 'corner radius')
        if radius > 0.5 * min(length, width):
            raise ValueError(
                f'corner_radius must be <= min(length, width) / 2 = {0.5 * min(length, width)!r}'
                f' m, got {self.corner_radius!r}')
        object.__setattr__(self, 'length', length)
        object.__setattr__(self, 'width', width)
        object.__setattr__(self, 'corner_radius', radius)
        self._setup_placement(self.center, self.normal, self.rotation)
        hu, hw = 0.5 * length - radius, 0.5 * width - radius   # half straight edges
        quarter = 0.5 * math.pi * radius
        # Segment lengths from s = 0: half +u edge, corner, w edge, corner, -u edge, corner,
        # -w edge, corner, half +u edge.
        lengths = [hw, quarter, 2 * hu, quarter, 2 * hw, quarter, 2 * hu, quarter, hw]
        starts = np.concatenate(([0.0], np.cumsum(lengths)))
        object.__setattr__(self, '_starts', starts[:-1])
        object.__setattr__(self, '_perimeter', float(starts[-1]))
        object.__setattr__(self, '_start_list', [float(x) for x in starts[:-1]])
        object.__setattr__(self, '_edge_list',
                           [(float(u), float(w)) for u, w in _edge_starts(hu, hw, radius)])

    def points(self, s: ArrayLike) -> PathPoints:
        """Position, unit tangent and curvature vector at arc length(s) ``s`` [m] (exact)."""
        arc = self._reduce(s)
        starts: NDArray[np.float64] = getattr(self, '_starts')
        r = self.corner_radius
        hu, hw = 0.5 * self.length - r, 0.5 * self.width - r
        segment = np.clip(np.searchsorted(starts, arc, side='right') - 1, 0, 8)
        local = arc - starts[segment]
        # The direction at the segment's start: pi/2 + k pi/2 for segments 2k and 2k + 1.
        heading0 = 0.5 * math.pi * (1 + segment // 2)
        corner = segment % 2 == 1
        # Corner centres (+-hu, +-hw) for corners 1, 3, 5, 7, ordered counter-clockwise.
        signs_u = np.array([1.0, -1.0, -1.0, 1.0])[(segment // 2) % 4]
        signs_w = np.array([1.0, 1.0, -1.0, -1.0])[(segment // 2) % 4]
        heading = heading0 + np.where(corner, local / r, 0.0)
        tangent = np.stack((np.cos(heading), np.sin(heading)), -1)
        normal = np.stack((-tangent[..., 1], tangent[..., 0]), -1)
        # Straight segments: start point of the segment plus local * tangent.
        line_start = _edge_starts(hu, hw, r)[segment]
        line_point = line_start + local[..., None] * tangent
        arc_point = np.stack((signs_u * hu, signs_w * hw), -1) - r * normal
        q = np.where(corner[..., None], arc_point, line_point)
        curvature = np.where(corner[..., None], normal / r, 0.0 * normal)
        return self._place(arc, q, tangent, curvature)

    def _local(self, arc: float) -> tuple[float, float, float, float, float, float]:
        starts: list[float] = getattr(self, '_start_list')
        r = self.corner_radius
        segment = min(max(bisect_right(starts, arc) - 1, 0), 8)
        local = arc - starts[segment]
        quarter = segment // 2
        heading = 0.5 * math.pi * (1 + quarter)
        if segment % 2:
            heading += local / r
        tu, tw = math.cos(heading), math.sin(heading)
        nu, nw = -tw, tu
        if segment % 2:
            hu, hw = 0.5 * self.length - r, 0.5 * self.width - r
            su = (1.0, -1.0, -1.0, 1.0)[quarter % 4]
            sw = (1.0, 1.0, -1.0, -1.0)[quarter % 4]
            return su * hu - r * nu, sw * hw - r * nw, tu, tw, nu / r, nw / r
        u0, w0 = getattr(self, '_edge_list')[segment]
        return u0 + local * tu, w0 + local * tw, tu, tw, 0.0 * nu, 0.0 * nw


def _edge_starts(hu: float, hw: float, r: float) -> NDArray[np.float64]:
    """Local start points of the nine segments (only those of the straight ones are used)."""
    return np.array([
        (hu + r, 0.0), (hu + r, hw), (hu, hw + r), (-hu, hw + r), (-hu - r, hw),
        (-hu - r, -hw), (-hu, -hw - r), (hu, -hw - r), (hu + r, -hw)])


class _Numerical(_Placed):
    """Arc length of a regular closed curve ``q(t)``, ``t`` in ``[0, 2 pi)``, by quadrature."""

    def _curve(self, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                      NDArray[np.float64]]:
        raise NotImplementedError

    def _speed(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        # |q'(t)|. The quadrature and Newton's method call it most: Lemniscate and Lissajous12
        # override it with the same floating-point operations less those of q and q''.
        d1 = self._curve(t)[1]
        return np.hypot(d1[..., 0], d1[..., 1])

    def _integral(self, low: NDArray[np.float64],
                  high: NDArray[np.float64]) -> NDArray[np.float64]:
        half = 0.5 * (high - low)
        nodes = (0.5 * (high + low))[..., None] + half[..., None] * _GAUSS_NODES
        return half * (self._speed(nodes) @ _GAUSS_WEIGHTS)

    def _build_table(self) -> None:
        # Start from _PANELS equal panels; halve every panel whose 16-point rule disagrees with
        # the sum over its halves by more than 1e-16 of the perimeter (near-cusps need it).
        edges = np.linspace(0.0, math.tau, _PANELS + 1)
        for _ in range(_MAX_REFINEMENTS):
            low, high = edges[:-1], edges[1:]
            middle = 0.5 * (low + high)
            whole = self._integral(low, high)
            halves = self._integral(low, middle) + self._integral(middle, high)
            split = np.abs(whole - halves) > 1e-16 * halves.sum()
            if not split.any():
                break
            edges = np.sort(np.concatenate((edges, middle[split])))
        cumulative = np.concatenate(([0.0], np.cumsum(self._integral(edges[:-1], edges[1:]))))
        object.__setattr__(self, '_edges', edges)
        object.__setattr__(self, '_table', cumulative)
        object.__setattr__(self, '_perimeter', float(cumulative[-1]))
        object.__setattr__(self, '_arc_table', ArcLengthTable(
            edges, self._arc_at_parameter, self.parameter_at_arc_length, self._speed,
            self._perimeter))

    def _arc_at_parameter(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Arc length ``S(t)`` from ``t = 0`` (vectorised; ``t`` in about ``[0, 2 pi]``)."""
        edges: NDArray[np.float64] = getattr(self, '_edges')
        table: NDArray[np.float64] = getattr(self, '_table')
        t = np.asarray(t, dtype=float)
        panel = np.clip(np.searchsorted(edges, t, side='right') - 1, 0, edges.size - 2)
        return table[panel] + self._integral(edges[panel], t)

    def _curve_scalar(self, t: float) -> tuple[float, float, float, float, float, float]:
        raise NotImplementedError

    def _speed_scalar(self, t: float) -> float:
        raise NotImplementedError

    def _local(self, arc: float) -> tuple[float, float, float, float, float, float]:
        table: ArcLengthTable = getattr(self, '_arc_table')
        u, w, du, dw, ddu, ddw = self._curve_scalar(table.parameter(arc, self._speed_scalar))
        return (u, w) + _unit_speed_scalar(du, dw, ddu, ddw)

    def parameter_at_arc_length(self, s: ArrayLike) -> NDArray[np.float64]:
        """
        Curve parameter ``t`` in ``[0, 2 pi)`` at arc length(s) ``s`` (reduced modulo the loop).

        Parameters
        ----------
        s
            Arc length(s) [m].

        Returns
        -------
        NDArray[np.float64]
            The parameter(s), of the shape of ``s`` [rad].

        """
        arc = self._reduce(s)
        edges: NDArray[np.float64] = getattr(self, '_edges')
        table: NDArray[np.float64] = getattr(self, '_table')
        panel = np.clip(np.searchsorted(table, arc, side='right') - 1, 0, edges.size - 2)
        low, high = edges[panel], edges[panel + 1]
        base = table[panel]
        t = low + (high - low) * (arc - base) / (table[panel + 1] - base)
        for _ in range(_NEWTON_ITERATIONS):
            residual = base + self._integral(low, t) - arc
            step = residual / self._speed(t)
            t = np.clip(t - step, low, high)
            if np.all(np.abs(step) <= 1e-15 * math.tau):
                break
        return t

    def points(self, s: ArrayLike) -> PathPoints:
        """Position, unit tangent and curvature vector at arc length(s) ``s`` [m]."""
        arc = self._reduce(s)
        q, d1, d2 = self._curve(self.parameter_at_arc_length(arc))
        return self._place(arc, q, *_unit_speed(d1, d2))


@dataclass(frozen=True)
class Lemniscate(_Numerical):
    """
    Lemniscate of Bernoulli (figure eight) of half-length ``a`` along the local u axis.

    ``q(t) = a (cos t, sin t cos t) / (1 + sin^2 t)``: ``s = 0`` at the +u tip, the right lobe
    counter-clockwise, the left one clockwise; crossing the centre at ``t = pi/2, 3 pi/2``.
    Arc length is numerical (see the module docstring).

    Parameters
    ----------
    a
        Half-length [m], finite, ``> 0`` (the lobes are ``a / (2 sqrt 2)`` high).
    center, normal, rotation
        Placement, as for :class:`Circle`.

    Raises
    ------
    ValueError
        If a field is non-finite or out of its range; the message names the field.

    """

    a: float = 0.2
    center: tuple[float, float, float] = (0.0, 0.5, 0.2)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    rotation: float = 0.0

    def __post_init__(self) -> None:
        """Validate the fields and tabulate the arc length."""
        object.__setattr__(self, 'a', _positive('a', self.a, 'half-length'))
        self._setup_placement(self.center, self.normal, self.rotation)
        self._build_table()

    def _curve(self, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                      NDArray[np.float64]]:
        a = self.a
        c, s = np.cos(t), np.sin(t)
        d = 1.0 + s * s
        dd = 2.0 * s * c             # d'
        ddd = 2.0 * (c * c - s * s)  # d''
        u, w = c, s * c              # numerators over a
        du, dw = -s, c * c - s * s
        ddu, ddw = -c, -4.0 * s * c
        q = np.stack((u / d, w / d), -1)
        first = np.stack(((du * d - u * dd) / d ** 2, (dw * d - w * dd) / d ** 2), -1)
        second = np.stack([
            (num2 * d - num * ddd) / d ** 2 - 2.0 * dd * (num1 * d - num * dd) / d ** 3
            for num, num1, num2 in ((u, du, ddu), (w, dw, ddw))], -1)
        return a * q, a * first, a * second

    def _speed(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        a = self.a
        c, s = np.cos(t), np.sin(t)
        d = 1.0 + s * s
        dd = 2.0 * s * c
        u, w = c, s * c
        du, dw = -s, c * c - s * s
        return np.hypot(a * ((du * d - u * dd) / d ** 2), a * ((dw * d - w * dd) / d ** 2))

    def _curve_scalar(self, t: float) -> tuple[float, float, float, float, float, float]:
        a = self.a
        c, s = math.cos(t), math.sin(t)
        d = 1.0 + s * s
        dd = 2.0 * s * c
        ddd = 2.0 * (c * c - s * s)
        u, w = c, s * c
        du, dw = -s, c * c - s * s
        ddu, ddw = -c, -4.0 * s * c
        d2, d3 = d * d, d * d * d
        return (a * u / d, a * w / d, a * (du * d - u * dd) / d2, a * (dw * d - w * dd) / d2,
                a * ((ddu * d - u * ddd) / d2 - 2.0 * dd * (du * d - u * dd) / d3),
                a * ((ddw * d - w * ddd) / d2 - 2.0 * dd * (dw * d - w * dd) / d3))

    def _speed_scalar(self, t: float) -> float:
        s = math.sin(t)
        return self.a / math.sqrt(1.0 + s * s)


@dataclass(frozen=True)
class Lissajous12(_Numerical):
    """
    The 1:2 Lissajous curve ``q(t) = (a sin t, b sin(2 t + phase))``.

    With ``phase = 0`` it is a figure eight (Gerono's lemniscate). ``s = 0`` at ``t = 0``.
    Arc length is numerical (see the module docstring).

    Parameters
    ----------
    a
        Amplitude along the local u axis [m], finite, ``> 0``.
    b
        Amplitude along the local w axis [m], finite, ``> 0``.
    phase
        Phase of the second harmonic [rad], finite, ``|cos phase| >= 0.05`` (at
        ``cos phase = 0`` the curve stops and retraces a parabola: not a regular loop).
    center, normal, rotation
        Placement, as for :class:`Circle`.

    Raises
    ------
    ValueError
        If a field is non-finite or out of its range; the message names the field.

    """

    a: float = 0.2
    b: float = 0.1
    phase: float = 0.0
    center: tuple[float, float, float] = (0.0, 0.5, 0.2)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    rotation: float = 0.0

    def __post_init__(self) -> None:
        """Validate the fields and tabulate the arc length."""
        object.__setattr__(self, 'a', _positive('a', self.a, 'u amplitude'))
        object.__setattr__(self, 'b', _positive('b', self.b, 'w amplitude'))
        phase = require_finite('phase', self.phase)
        if abs(math.cos(phase)) < 0.05:
            raise ValueError(
                f'phase must have |cos phase| >= 0.05 (a regular loop), got {self.phase!r}')
        object.__setattr__(self, 'phase', phase)
        self._setup_placement(self.center, self.normal, self.rotation)
        self._build_table()

    def _curve(self, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                      NDArray[np.float64]]:
        a, b = self.a, self.b
        angle = 2.0 * t + self.phase
        s2, c2 = np.sin(angle), np.cos(angle)
        st, ct = np.sin(t), np.cos(t)
        return (np.stack((a * st, b * s2), -1), np.stack((a * ct, 2.0 * b * c2), -1),
                np.stack((-a * st, -4.0 * b * s2), -1))

    def _speed(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        a, b = self.a, self.b
        return np.hypot(a * np.cos(t), 2.0 * b * np.cos(2.0 * t + self.phase))

    def _curve_scalar(self, t: float) -> tuple[float, float, float, float, float, float]:
        a, b = self.a, self.b
        angle = 2.0 * t + self.phase
        s2, c2 = math.sin(angle), math.cos(angle)
        st, ct = math.sin(t), math.cos(t)
        return a * st, b * s2, a * ct, 2.0 * b * c2, -a * st, -4.0 * b * s2

    def _speed_scalar(self, t: float) -> float:
        du = self.a * math.cos(t)
        dw = 2.0 * self.b * math.cos(2.0 * t + self.phase)
        return math.sqrt(du * du + dw * dw)
