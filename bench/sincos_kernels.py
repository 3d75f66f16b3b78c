"""Hand-written vectorised sine and cosine: the baseline of the ``core.sincos`` bench rows.

The batch plant once evaluated its sines and cosines with these (fdlibm's polynomial kernels
after a Cody-Waite reduction, and a short Taylor series for the small RK4 stage angles), on the
assumption that numpy's ``sin``/``cos`` call libm once per element. numpy now has vectorised
float64 ``sin``/``cos`` of its own; the rows compare the two at the batch sizes used, so this
module is kept only to measure against. Both functions agree with numpy to about 1 ulp.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ['sincos', 'sincos_small']

_INV_PIO2 = 6.36619772367581382433e-01      # 2 / pi
_PIO2_HI = 1.57079632673412561417e+00       # first 33 bits of pi / 2 (k * _PIO2_HI is exact)
_PIO2_LO = 6.07710050650619224932e-11       # pi / 2 - _PIO2_HI
_SIN_KERNEL = (1.58969099521155010221e-10, -2.50507602534068634195e-08,
               2.75573137070700676789e-06, -1.98412698298579493134e-04,
               8.33333333332248946124e-03)  # fdlibm __kernel_sin S6..S2 (S1 below)
_SIN_S1 = -1.66666666666666324348e-01
_COS_KERNEL = (-1.13596475577881948265e-11, 2.08757232129817482790e-09,
               -2.75573143513906633035e-07, 2.48015872894767294178e-05,
               -1.38888888888741095749e-03, 4.16666666666666019037e-02)  # C6..C1
_QUAD_COS = np.array([1.0, 0.0, -1.0, 0.0])  # cos(q pi / 2)
_QUAD_SIN = np.array([0.0, 1.0, 0.0, -1.0])  # sin(q pi / 2)
_SINCOS_RANGE = 1e6                          # |angle| beyond this: numpy's sin/cos
_TAYLOR_LIMIT = 2.0**-57                     # truncation error of the short series
_SMALL_ANGLE = 0.8                           # sincos_small: numpy's sin/cos beyond this
_TAYLOR_TERMS = 12
# sin a = a (1 + z (-1/3! + z (1/5! - ...))), cos a = 1 + z (-1/2! + z (1/4! - ...)), z = a^2,
# coefficients highest first; with n terms the remainder is below _TAYLOR_LIMIT for
# |a| <= _SIN_BOUNDS[n - 1] (resp. _COS_BOUNDS[n - 1]).
_SIN_TAYLOR = tuple((-1.0) ** j / math.factorial(2 * j + 1)
                    for j in range(_TAYLOR_TERMS, 0, -1))
_COS_TAYLOR = tuple((-1.0) ** j / math.factorial(2 * j) for j in range(_TAYLOR_TERMS, 0, -1))
_SIN_BOUNDS = tuple((_TAYLOR_LIMIT * math.factorial(2 * n + 3)) ** (1.0 / (2 * n + 3))
                    for n in range(1, _TAYLOR_TERMS + 1))
_COS_BOUNDS = tuple((_TAYLOR_LIMIT * math.factorial(2 * n + 2)) ** (1.0 / (2 * n + 2))
                    for n in range(1, _TAYLOR_TERMS + 1))


def _horner(z: np.ndarray, coefs: Sequence[float], out: np.ndarray) -> np.ndarray:
    """``out = (((c0 z + c1) z + c2) ... ) z`` (the last coefficient is multiplied by z too)."""
    np.multiply(z, coefs[0], out=out)
    for coef in coefs[1:]:
        np.add(out, coef, out=out)
        np.multiply(out, z, out=out)
    return out


def sincos(angle: np.ndarray, sin_out: np.ndarray, cos_out: np.ndarray,
           work: np.ndarray) -> None:
    """``sin`` and ``cos`` of ``angle`` (1-D) into the given arrays, to about 1 ulp.

    Cody-Waite reduction ``angle = k pi/2 + r`` (``|r| <= pi/4``), the fdlibm kernels for
    ``sin r`` and ``cos r``, and the quadrant ``q = k mod 4``:
    ``sin(angle) = sin r cos(q pi/2) + cos r sin(q pi/2)``, likewise ``cos``. ``work`` is
    scratch of shape ``(3, n)``.
    """
    peak = float(np.max(np.abs(angle))) if angle.size else 0.0
    if not peak < _SINCOS_RANGE:  # also NaN
        np.sin(angle, out=sin_out)
        np.cos(angle, out=cos_out)
        return
    k, r, z = work[0], work[1], work[2]
    np.multiply(angle, _INV_PIO2, out=k)
    np.rint(k, out=k)
    np.multiply(k, _PIO2_HI, out=r)
    np.subtract(angle, r, out=r)
    np.multiply(k, _PIO2_LO, out=z)
    np.subtract(r, z, out=r)
    np.multiply(r, r, out=z)
    # sin r = r + r z (S1 + z (S2 + ... + z S6))
    s = _horner(z, _SIN_KERNEL, sin_out)
    np.add(s, _SIN_S1, out=s)
    np.multiply(s, z, out=s)
    np.multiply(s, r, out=s)
    np.add(s, r, out=s)
    # cos r = 1 - z/2 + z^2 (C1 + z (C2 + ... + z C6))
    c = _horner(z, _COS_KERNEL[:-1], cos_out)
    np.add(c, _COS_KERNEL[-1], out=c)
    np.multiply(c, z, out=c)
    np.multiply(c, z, out=c)
    np.multiply(z, -0.5, out=z)
    np.add(z, 1.0, out=z)
    np.add(c, z, out=c)
    quadrant = k.astype(np.int64)
    np.bitwise_and(quadrant, 3, out=quadrant)
    qc = _QUAD_COS.take(quadrant)
    qs = _QUAD_SIN.take(quadrant)
    # sin(a) = s qc + c qs, cos(a) = c qc - s qs (products with 0 and +-1 are exact)
    np.multiply(s, qs, out=r)
    np.multiply(c, qs, out=z)
    np.multiply(s, qc, out=s)
    np.add(s, z, out=s)          # sin(angle)
    np.multiply(c, qc, out=c)
    np.subtract(c, r, out=c)     # cos(angle)


def sincos_small(angle: np.ndarray, sin_out: np.ndarray, cos_out: np.ndarray,
                 work: np.ndarray, peak: float | None = None) -> None:
    """``sin`` and ``cos`` of small angles by a Taylor series cut where its remainder is below
    ``2^-57`` for the largest ``|angle|`` (numpy's sin/cos beyond 0.8 rad). ``work``: ``(n,)``;
    ``peak``: a bound on ``|angle|`` if the caller knows one.

    The RK4 stage angles are small (``h |w|``, a few hundredths of a radian), where four or
    five terms suffice.
    """
    if peak is None:
        peak = float(np.max(np.abs(angle))) if angle.size else 0.0
    if not peak <= _SMALL_ANGLE:
        np.sin(angle, out=sin_out)
        np.cos(angle, out=cos_out)
        return
    n_sin = next(n for n, bound in enumerate(_SIN_BOUNDS, start=1) if peak <= bound)
    n_cos = next(n for n, bound in enumerate(_COS_BOUNDS, start=1) if peak <= bound)
    z = work
    np.multiply(angle, angle, out=z)
    _horner(z, _SIN_TAYLOR[-n_sin:], sin_out)
    np.multiply(sin_out, angle, out=sin_out)
    np.add(sin_out, angle, out=sin_out)
    _horner(z, _COS_TAYLOR[-n_cos:], cos_out)
    np.add(cos_out, 1.0, out=cos_out)
