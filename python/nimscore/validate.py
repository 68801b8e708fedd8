"""Argument checks shared by every module, raising :mod:`nimscore.errors` exceptions.

Every check takes ``(name, value, ...)`` in that order: ``name`` is the argument
as the caller spelled it, and it becomes the ``.argument`` of the error. A
check returns the value converted (``int``, ``float``, ``bool`` or a NumPy
array), so a caller writes ``n = validate.integer("n_samples", n, lo=1)``.

Types that are wrong raise :class:`~nimscore.errors.InputTypeError`, values
that are wrong raise :class:`~nimscore.errors.InputError`. ``bool`` is never
accepted where a number is expected.

This module is the bottom layer with :mod:`nimscore.errors`: it imports
nothing else of nimscore.

Examples
--------
>>> from nimscore import validate
>>> validate.positive("range_m", 10)
10.0
>>> validate.integer("n_samples", 500, lo=1, hi=5000)
500
>>> try:
...     validate.timeout("timeout", float("inf"))
... except validate.InputError as exc:
...     print(exc)
timeout: must be a finite number > 0, got inf
"""

from __future__ import annotations

import math
import numbers
import os
from typing import Any

import numpy as np

from .errors import InputError, InputTypeError

__all__ = [
    "InputError",
    "InputTypeError",
    "array",
    "finite",
    "flag",
    "in_range",
    "integer",
    "nonnegative",
    "positive",
    "real",
    "threads",
    "timeout",
]


def _is_bool(value: object) -> bool:
    return isinstance(value, (bool, np.bool_))


def integer(name: str, value: object, *, lo: int | None = None, hi: int | None = None) -> int:
    """``value`` as an ``int``, optionally within ``[lo, hi]``.

    ``value`` is typed ``object`` on purpose: with a parameter annotated ``int``
    mypy would take the ``numbers.Integral`` check as always failing (typeshed's
    ``int`` does not derive from it) and skip everything after it as unreachable.

    Examples
    --------
    >>> integer("k", 3, lo=1)
    3
    >>> try:
    ...     integer("k", 2.5)
    ... except InputTypeError as exc:
    ...     print(exc.argument)
    k
    """
    if _is_bool(value) or not isinstance(value, numbers.Integral):
        raise InputTypeError(name, f"expected int, got {type(value).__name__}")
    v = int(value)
    if lo is not None and v < lo:
        raise InputError(name, _bounds_message(v, lo, hi))
    if hi is not None and v > hi:
        raise InputError(name, _bounds_message(v, lo, hi))
    return v


def _bounds_message(v: object, lo: object, hi: object) -> str:
    if lo is not None and hi is not None:
        return f"must be in [{lo}, {hi}], got {v}"
    if lo is not None:
        return f"must be >= {lo}, got {v}"
    return f"must be <= {hi}, got {v}"


def real(name: str, value: object) -> float:
    """``value`` as a ``float``, which may be NaN or infinite.

    Examples
    --------
    >>> real("x", 2)
    2.0
    """
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise InputTypeError(name, f"expected a real number, got {type(value).__name__}")
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range, e.g. 10**400
        raise InputError(name, "is beyond the float64 range") from None


def finite(name: str, value: object) -> float:
    """``value`` as a finite ``float``.

    Examples
    --------
    >>> finite("offset_m", -1.5)
    -1.5
    """
    v = real(name, value)
    if not math.isfinite(v):
        raise InputError(name, f"must be finite, got {v}")
    return v


def positive(name: str, value: object) -> float:
    """``value`` as a finite ``float`` > 0.

    Examples
    --------
    >>> positive("speed_m_s", 0.2)
    0.2
    """
    v = real(name, value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(name, f"must be a finite number > 0, got {v}")
    return v


def nonnegative(name: str, value: object) -> float:
    """``value`` as a finite ``float`` >= 0.

    Examples
    --------
    >>> nonnegative("gap_m", 0)
    0.0
    """
    v = real(name, value)
    if not (math.isfinite(v) and v >= 0):
        raise InputError(name, f"must be a finite number >= 0, got {v}")
    return v


def in_range(
    name: str,
    value: object,
    lo: float,
    hi: float,
    *,
    unit: str = "",
    open_hi: bool = False,
) -> float:
    """``value`` as a finite ``float`` in ``[lo, hi]`` (``[lo, hi)`` with ``open_hi``).

    Examples
    --------
    >>> in_range("probability", 0.25, 0.0, 1.0, open_hi=True)
    0.25
    """
    v = finite(name, value)
    if v < lo or v > hi or (open_hi and v == hi):
        close = ")" if open_hi else "]"
        raise InputError(name, f"must be in [{lo}, {hi}{close}{unit}, got {v}")
    return v


def timeout(name: str, value: object) -> float:
    """A timeout in seconds: a finite ``float`` > 0 (``inf`` would never return).

    Examples
    --------
    >>> timeout("timeout", 0.5)
    0.5
    """
    return positive(name, value)


def flag(name: str, value: object) -> bool:
    """``value`` as a ``bool``; only ``True``/``False`` (or NumPy's) are accepted.

    Examples
    --------
    >>> flag("strict", False)
    False
    """
    if not _is_bool(value):
        raise InputTypeError(name, f"expected bool, got {type(value).__name__}")
    return bool(value)


def threads(name: str, value: object) -> int:
    """Worker threads: ``value`` checked (>= 1), or with ``None`` the CPUs this
    process may use.

    Examples
    --------
    >>> threads("threads", 2)
    2
    >>> threads("threads", None) >= 1
    True
    """
    if value is None:
        if hasattr(os, "sched_getaffinity"):
            return len(os.sched_getaffinity(0))
        return os.cpu_count() or 1
    return integer(name, value, lo=1)


def array(
    name: str,
    value: Any,
    dtype: type | np.dtype[Any],
    *,
    ndim: int | None = 1,
    finite: bool = False,
) -> np.ndarray:
    """``value`` as a C-contiguous array of real numbers of ``dtype``.

    Parameters
    ----------
    name : str
        The argument's name.
    value : array_like
        What the caller passed.
    dtype : numpy dtype
        The dtype of the result. An integer ``dtype`` accepts floats only
        when they hold whole numbers.
    ndim : int or None
        Required number of dimensions (``None``: any).
    finite : bool
        Refuse NaN and infinities.

    Examples
    --------
    >>> array("x", [1, 2, 3], np.float64)
    array([1., 2., 3.])
    >>> try:
    ...     array("x", [[1.0]], np.float64)
    ... except InputTypeError as exc:
    ...     print(exc)
    x: must have 1 dimension(s), got 2
    """
    try:
        a = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise InputTypeError(name, f"cannot be read as an array ({exc})") from exc
    if a.dtype.kind not in "iuf":
        raise InputTypeError(name, f"must hold real numbers, got dtype {a.dtype}")
    if ndim is not None and a.ndim != ndim:
        raise InputTypeError(name, f"must have {ndim} dimension(s), got {a.ndim}")
    target = np.dtype(dtype)
    if target.kind in "iu" and a.dtype.kind == "f":
        if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise InputError(name, "must hold whole numbers")
    if finite and a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise InputError(name, "must be finite")
    return np.ascontiguousarray(a, dtype=target)
