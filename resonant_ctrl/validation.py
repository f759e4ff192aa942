"""Validators shared by the libraries: each names the quantity, the value and what is allowed."""

from __future__ import annotations

import math


def require_real(name: str, value: float) -> float:
    """
    Return ``value`` as a float; infinities are allowed, NaN and non-numbers are not.

    Raises
    ------
    ValueError
        If ``value`` is not a real number.

    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a real number, got {value!r}') from None
    if math.isnan(number):
        raise ValueError(f'{name} must be a real number, got {value!r}')
    return number


def require_finite(name: str, value: float) -> float:
    """
    Return ``value`` as a float, or raise if it is not a finite number.

    Raises
    ------
    ValueError
        If ``value`` is not a finite real number.

    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    return number


def require_positive(name: str, value: float, unit: str = '') -> float:
    """
    Return ``value`` as a float, or raise if it is not finite and > 0.

    Raises
    ------
    ValueError
        If ``value`` is not a finite number greater than zero.

    """
    number = require_finite(name, value)
    if number <= 0.0:
        raise ValueError(f'{name} must be > 0{" " + unit if unit else ""}, got {value!r}')
    return number
