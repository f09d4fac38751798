"""Elementary functions that give the same bits on every machine.

Why (docs/DECISIONS.md "Bitwise the same on every x86-64 machine"): the platform's
transcendental functions are not the same function everywhere. glibc's libm picks an FMA or an
SSE2 build of ``sin``, ``cos``, ``exp``, ``log``, ``pow``, ``atan``… at load time by the CPU
(about 7 in 10 000 random arguments give a result one ulp apart between the two, measured here),
and NumPy's float64 ``power``, ``sin``, ``cos``, ``exp`` on arrays run Intel's SVML on AVX-512
machines and libm elsewhere. A DEM flow is chaotic: one ulp in one grain's mass grows into a
different packing and a different force history. Every transcendental value that enters a
solver's state or constants is therefore taken from here:

* setup-time scalars (gravity, friction coefficients, damping from restitution, the Hertz
  constants, K0): :func:`sin`, :func:`cos`, :func:`tan`, :func:`atan`, :func:`atan2`,
  :func:`acos`, :func:`exp`, :func:`log`, :func:`pow`, :func:`gamma`. Each is evaluated with
  Python's :mod:`decimal` (the mpdecimal library: software arithmetic, specified to the digit,
  the same on every platform) to 40 significant digits and rounded once to the nearest double,
  so the result is the correctly rounded value (unless the exact value lies within 1e-40 of a
  rounding boundary — and even then every machine rounds the same 40 digits the same way).
  Cost: 20–200 µs a call, for the dozen constants of a run.
* per-step angles inside compiled kernels (a rotating body's pose every step):
  :func:`sin_cos`, plain binary64 arithmetic only (Cody–Waite reduction by π/2 in three parts,
  Taylor polynomials of degree 17 and 18 on [−π/4, π/4]), within 2 ulp of the true values for
  |x| < 1e5 rad; written once in Python and compiled by numba for the kernels
  (``numba.njit(sin_cos)``), which gives the same bits because numba compiles IEEE operations
  without fast-math or contraction (tests/unit/test_detmath.py checks both).

Square roots need nothing: IEEE 754 requires ``sqrt`` to be correctly rounded, and every x86-64
instruction set does it in hardware. Integer powers are written as products (``r * r * r``,
two roundings, the same everywhere), never as ``r ** 3`` on NumPy arrays.
"""

from __future__ import annotations

import decimal as _dec
import math as _math
from decimal import Decimal as _D

_PREC = 40
_CTX = _dec.Context(prec=_PREC + 10, rounding=_dec.ROUND_HALF_EVEN, Emax=999999, Emin=-999999)


def _pi() -> _D:
    """π to _PREC + 10 digits (the Python decimal documentation's series recipe)."""
    with _dec.localcontext(_CTX) as c:
        c.prec += 5
        three = _D(3)
        lasts, t, s, n, na, d, da = 0, three, 3, 1, 0, 0, 24
        while s != lasts:
            lasts = s
            n, na = n + na, na + 8
            d, da = d + da, da + 32
            t = (t * n) / d
            s += t
    return +s


_PI = _pi()
_HALF_PI = _PI / 2
_TWO_PI = _PI * 2


def _d(x: float) -> _D:
    if not _math.isfinite(x):
        raise ValueError(f"detmath: argument {x!r} is not finite")
    return _D(float(x))          # exact: every double is a finite decimal fraction


def _out(v: _D) -> float:
    return float(v)              # correctly rounded decimal → double (CPython's dtoa)


def _sin_cos_dec(x: _D) -> tuple[_D, _D]:
    """(sin x, cos x) in decimal: reduction by 2π, then Taylor series to the working precision."""
    with _dec.localcontext(_CTX):
        r = x.remainder_near(_TWO_PI)          # |r| ≤ π
        r2 = r * r
        eps = _D(10) ** (-(_PREC + 8))
        s, term, k = r, r, 1
        while abs(term) > eps:
            term = -term * r2 / ((2 * k) * (2 * k + 1))
            s += term
            k += 1
        c, term, k = _D(1), _D(1), 1
        while abs(term) > eps:
            term = -term * r2 / ((2 * k - 1) * (2 * k))
            c += term
            k += 1
    return s, c


def sin(x: float) -> float:
    """sin x (x in rad), correctly rounded."""
    return _out(_sin_cos_dec(_d(x))[0])


def cos(x: float) -> float:
    """cos x (x in rad), correctly rounded."""
    return _out(_sin_cos_dec(_d(x))[1])


def tan(x: float) -> float:
    """tan x (x in rad), correctly rounded."""
    s, c = _sin_cos_dec(_d(x))
    with _dec.localcontext(_CTX):
        return _out(s / c)


def _atan_dec(x: _D) -> _D:
    """atan x in decimal: three argument halvings atan x = 2 atan(x / (1 + √(1 + x²))), then the
    alternating series x − x³/3 + x⁵/5 − … (|x| ≤ tan(π/16) < 0.2 after halving a value ≤ 1)."""
    with _dec.localcontext(_CTX):
        sign = -1 if x < 0 else 1
        x = abs(x)
        invert = x > 1
        if invert:
            x = 1 / x
        halvings = 0
        while x > _D("0.2"):
            x = x / (1 + (1 + x * x).sqrt())
            halvings += 1
        x2, term, s, k = x * x, x, x, 1
        eps = _D(10) ** (-(_PREC + 8))
        while abs(term) > eps:
            term = -term * x2
            s += term / (2 * k + 1)
            k += 1
        s = s * (2 ** halvings)
        if invert:
            s = _HALF_PI - s
        return sign * s


def atan(x: float) -> float:
    """atan x, rad, correctly rounded."""
    return _out(_atan_dec(_d(x)))


def atan2(y: float, x: float) -> float:
    """atan2(y, x) ∈ (−π, π], rad, correctly rounded (y = x = 0 gives 0)."""
    Y, X = _d(y), _d(x)
    with _dec.localcontext(_CTX):
        if X > 0:
            return _out(_atan_dec(Y / X))
        if X < 0:
            a = _atan_dec(Y / X)
            return _out(a + _PI if Y >= 0 else a - _PI)
        if Y > 0:
            return _out(_HALF_PI)
        if Y < 0:
            return _out(-_HALF_PI)
        return 0.0


def acos(x: float) -> float:
    """acos x ∈ [0, π] for −1 ≤ x ≤ 1, rad, correctly rounded."""
    if not -1.0 <= x <= 1.0:
        raise ValueError(f"detmath.acos: {x!r} outside [-1, 1]")
    X = _d(x)
    with _dec.localcontext(_CTX):
        s = (1 - X * X).sqrt()
    return atan2(_out(s), x) if s != 0 else (0.0 if x > 0 else _out(_PI))


def exp(x: float) -> float:
    """eˣ, correctly rounded (decimal's exp is)."""
    with _dec.localcontext(_CTX):
        return _out(_d(x).exp())


def log(x: float) -> float:
    """ln x for x > 0, correctly rounded."""
    if not x > 0:
        raise ValueError(f"detmath.log: {x!r} is not > 0")
    with _dec.localcontext(_CTX):
        return _out(_d(x).ln())


def pow(x: float, y: float) -> float:  # noqa: A001 — the name users expect
    """xʸ for x > 0 (any finite y), or x ≥ 0 with an integral y ≥ 0, correctly rounded."""
    X, Y = _d(x), _d(y)
    with _dec.localcontext(_CTX):
        if Y == Y.to_integral_value() and Y >= 0 and abs(Y) < 10000:
            return _out(X ** int(Y))
        if not x > 0:
            raise ValueError(f"detmath.pow: base {x!r} must be > 0 for the exponent {y!r}")
        return _out((Y * X.ln()).exp())


# Bernoulli numbers B_2k, k = 1…10, for the Stirling series of ln Γ
_BERNOULLI = ((1, 6), (-1, 30), (1, 42), (-1, 30), (5, 66), (-691, 2730), (7, 6), (-3617, 510),
              (43867, 798), (-174611, 330))


def gamma(x: float) -> float:
    """Γ(x) for 0 < x ≤ 100, correctly rounded: Γ(x) = Γ(x + n)/(x(x+1)…(x+n−1)) with x + n ≥ 40 and
    the Stirling series ln Γ(z) = (z − ½) ln z − z + ½ ln 2π + Σ B₂ₖ/(2k(2k−1) z^(2k−1)), whose
    first omitted term is below 1e-45 at z ≥ 40."""
    if not 0.0 < x <= 100.0:
        raise ValueError(f"detmath.gamma: {x!r} outside (0, 100]")
    with _dec.localcontext(_CTX):
        z = _d(x)
        prod = _D(1)
        while z < 40:
            prod *= z
            z += 1
        lg = (z - _D("0.5")) * z.ln() - z + (_TWO_PI.ln() / 2)
        zp = z
        for k, (num, den) in enumerate(_BERNOULLI, start=1):
            lg += _D(num) / _D(den) / (2 * k * (2 * k - 1) * zp)
            zp *= z * z
        return _out(lg.exp() / prod)


# ------------------------------------------------------------------ per-step angles (kernels)
# π/2 split into three doubles (33 + 33 + 53 significant bits): k·P1 and k·P2 are exact for
# |k| < 2^20, so r = ((x − k·P1) − k·P2) − k·P3 is the reduced argument to about 2^-100 relative.
_P1 = 1.5707963267341256                     # π/2 to 33 bits
_P2 = 6.077100506303966e-11                  # the next 33 bits
_P3 = 2.0222666090445085e-21                 # the rest
_TWO_OVER_PI = 0.6366197723675814
_S = (-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0, -1.0 / 39916800.0, 1.0 / 6227020800.0,
      -1.0 / 1307674368000.0, 1.0 / 355687428096000.0)
_C = (-1.0 / 2.0, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0, 1.0 / 479001600.0,
      -1.0 / 87178291200.0, 1.0 / 20922789888000.0, -1.0 / 6402373705728000.0)


def sin_cos(x):
    """(sin x, cos x) for a finite x (rad) in binary64 arithmetic only — the same bits in CPython
    and in numba-compiled kernels on every IEEE-754 machine; within 2 ulp of the true values
    for |x| < 1e5 (reduction exact to ~2^-100 for |x| < 2^20 π/2; beyond, still deterministic).
    sin r = r + r³ Σ Sₖ r²ᵏ (terms to r¹⁷) and cos r = 1 + r² Σ Cₖ r²ᵏ (to r¹⁸) on |r| ≤ π/4,
    whose first omitted terms are below 3e-19 and 4e-21."""
    k = float(int(x * _TWO_OVER_PI + (0.5 if x >= 0.0 else -0.5)))
    r = ((x - k * _P1) - k * _P2) - k * _P3
    z = r * r
    ps = _S[7]
    ps = ps * z + _S[6]
    ps = ps * z + _S[5]
    ps = ps * z + _S[4]
    ps = ps * z + _S[3]
    ps = ps * z + _S[2]
    ps = ps * z + _S[1]
    ps = ps * z + _S[0]
    s = r + r * z * ps
    pc = _C[8]
    pc = pc * z + _C[7]
    pc = pc * z + _C[6]
    pc = pc * z + _C[5]
    pc = pc * z + _C[4]
    pc = pc * z + _C[3]
    pc = pc * z + _C[2]
    pc = pc * z + _C[1]
    pc = pc * z + _C[0]
    c = 1.0 + z * pc
    q = int(k) & 3
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s


# ------------------------------------------------------------------ small vectors
def dot3(a, b) -> float:
    """a · b of two 3-vectors as (a₀b₀ + a₁b₁) + a₂b₂ — not ``a @ b``, which goes to the BLAS
    library, whose kernel (and its use of FMA) is chosen by the CPU at run time."""
    return (float(a[0]) * float(b[0]) + float(a[1]) * float(b[1])) + float(a[2]) * float(b[2])


def norm3(a) -> float:
    """|a| of a 3-vector: √(a · a) with :func:`dot3` (not ``np.linalg.norm``: BLAS)."""
    return _math.sqrt(dot3(a, a))
