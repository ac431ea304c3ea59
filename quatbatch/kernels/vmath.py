"""Branch-free transcendental functions that LLVM can vectorize, float64 and float32.

Numba lowers ``math.sin``/``math.atan2`` to calls into libm, and a loop with a
call in it is never vectorized. The functions here are plain arithmetic with
selects instead of branches (``a if cond else b`` on values that are computed
anyway), so a kernel loop that uses them compiles to packed AVX2 instructions.

Each public name is generic: ``sincos(x)`` on a float32 computes in float32,
on a float64 in float64 (``numba.extending.overload`` picks the variant at
compile time). ``like(x, 2.0)`` gives the constant ``2.0`` in the type of ``x``,
so that kernels written once do not promote float32 to float64 with a literal.

Bounds (max error against the correctly rounded result, in ulp of the result;
asserted by tests/test_vmath.py against mpmath on dense grids, random sweeps of
the whole range and the special values):

============== ============================== ========== ==========
function       range                          float64    float32
============== ============================== ========== ==========
sincos         ``|x| <= FAST_MAX``            1 ulp      2 ulp
atan2          all finite and infinite input  2 ulp      2 ulp
asin, acos     [-1, 1]                        2 ulp      3 ulp
============== ============================== ========== ==========

(measured maxima: float64 sin 0.75, cos 0.68, atan2 1.04, asin 1.35, acos 1.29;
float32 sin 1.46, cos 1.45, atan2 1.81, asin 2.37, acos 2.11.)

``FAST_MAX`` is 2**26 rad (6.7e7) in float64 and ``FAST_MAX32`` 2**17 rad
(1.3e5) in float32.

Argument reduction is Cody-Waite with a three-part pi/2 (``P1 + P2 + P3``,
about 160 bits): the first step is one fused multiply-add (exact, since
``x - k P1`` is a multiple of ulp(P1) and smaller than 1), the rest is carried as
a double-double (float64) or in float32 with fused steps; so the reduced
argument keeps full relative accuracy even next to a multiple of pi/2 (tested for
every multiple below 1e5 rad). Beyond ``FAST_MAX`` (and for inf/NaN, which give
NaN anyway) kernels redo the row with libm in a second, rare loop (see
:func:`needs_libm`), so the hot loop stays free of calls.

Special values follow C99 Annex F: NaN in gives NaN out; ``sincos(±inf)`` is NaN;
``sin(±0) = ±0``; ``atan2`` of signed zeros and infinities as specified
(``atan2(±0, -0) = ±pi``, ``atan2(±inf, -inf) = ±3pi/4``, ...); subnormal input
gives the correctly signed tiny result (``sin(x) = x``, ``atan2(y, 1) = y``).

The coefficients are published ones: the sine and cosine kernels of fdlibm /
FreeBSD msun (``k_sin.c``, ``k_cos.c``) in float64, Cephes ``sinf``/``cosf``
in float32, and Cephes ``atan`` / ``atanf`` (Moshier) for the arctangent.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

from .._jit import OPTIONS

# (Numba's stub types ``overload``'s ``jit_options`` as a TypedDict without ``cache``,
# which it takes: each ``@overload(..., jit_options=OPTIONS)`` ignores that arg-type error.)

#: Largest |x| for which :func:`sincos` is within its bound; kernels send rows
#: with larger (or non-finite) arguments to libm.
FAST_MAX = 2.0**26
#: The same for float32 (its reduction has 24-bit parts and a 2**22 rounding trick).
FAST_MAX32 = 2.0**17

_f32 = np.float32


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` with one rounding (``llvm.fma``: vfmadd on AVX2, vectorizable)."""
    if isinstance(a, types.Float) and a == b == c:

        def codegen(context, builder, signature, args):
            ty = args[0].type
            fn = builder.module.declare_intrinsic("llvm.fma", [ty], ir.FunctionType(ty, [ty] * 3))
            return builder.call(fn, args)

        return a(a, b, c), codegen
    return None


@intrinsic
def _bits(typingctx, a):
    """The bit pattern of a float as an integer of the same width (a no-op bitcast)."""
    if a == types.float64 or a == types.float32:
        it = types.int64 if a == types.float64 else types.int32

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.IntType(it.bitwidth))

        return it(a), codegen
    return None


@intrinsic
def _from_bits(typingctx, i):
    if i == types.int64 or i == types.int32:
        ft = types.float64 if i == types.int64 else types.float32

        def codegen(context, builder, signature, args):
            ty = ir.DoubleType() if ft == types.float64 else ir.FloatType()
            return builder.bitcast(args[0], ty)

        return ft(i), codegen
    return None


# ---------------------------------------------------------------- float64

_MAGIC = 6755399441055744.0  # 1.5 * 2**52: x + M - M rounds x to an integer (|x| < 2**51)
_TWO_OVER_PI = 0.6366197723675814
# pi/2 = P1 + P2 + P3 + O(2**-160), each the double nearest to what is left
_P1 = 1.5707963267948966
_P2 = 6.123233995736766e-17
_P3 = -1.4973849048591698e-33

# fdlibm k_sin.c / k_cos.c, |r| <= pi/4 (~0.78), error < 1 ulp with the tail r_lo
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


def _sincos64(x):
    k = (x * _TWO_OVER_PI + _MAGIC) - _MAGIC
    r1 = fma(-k, _P1, x)  # exact
    c = k * _P2
    c_err = fma(k, _P2, -c)  # k P2 = c + c_err exactly
    # two-sum of r1 - c (either may be the larger one)
    h = r1 - c
    bb = h - r1
    e = (r1 - (h - bb)) + (-c - bb)
    lo = e - c_err - k * _P3
    hi = h + lo
    lo = lo - (hi - h)
    z = hi * hi
    w = z * z
    rs = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * hi
    s = hi - ((z * (0.5 * lo - v * rs) - lo) - v * _S1)
    rc = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w1 = 1.0 - hz
    co = w1 + (((1.0 - w1) - hz) + (z * rc - hi * lo))
    q = k - 4.0 * np.floor(0.25 * k)  # quadrant 0..3
    odd = q == 1.0 or q == 3.0
    sn = co if odd else s
    cn = s if odd else co
    sn = -sn if q >= 2.0 else sn
    cn = -cn if (q == 1.0 or q == 2.0) else cn
    sn = x if abs(x) < 1e-8 else sn  # sin x = x to the last bit; keeps -0 and subnormals
    return sn, cn


# Cephes atan.c: atan(t) = t + t z P(z)/Q(z), z = t^2, for |t| <= 0.66
_AP0 = -8.750608600031904122785e-1
_AP1 = -1.615753718733365076637e1
_AP2 = -7.500855792314704667340e1
_AP3 = -1.228866684490136173410e2
_AP4 = -6.485021904942025371773e1
_AQ0 = 2.485846490142306297962e1
_AQ1 = 1.650270098316988542046e2
_AQ2 = 4.328810604912902668951e2
_AQ3 = 4.853903996359136964868e2
_AQ4 = 1.945506571482613964425e2
_PIO4 = 0.7853981633974483
_PIO4_LO = 3.061616997868383e-17
_PIO2 = 1.5707963267948966
_PIO2_LO = 6.123233995736766e-17
_PI = 3.141592653589793
_PI_LO = 1.2246467991473532e-16
_T3P8 = 0.66  # Cephes's switch to the pi/4 offset (tan(3 pi/16) ~ 0.668)


def _atan2_64(y, x):
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    mx = ay if swap else ax
    mn = ax if swap else ay
    # atan(mn/mx) in [0, pi/4], as atan(N/D) with N/D = t in [0, 0.66] or, above
    # (the pi/4 offset), (mn - mx)/(mn + mx) = (t - 1)/(t + 1); halved above 1
    # so that the sum cannot overflow. mn - mx is exact there (Sterbenz).
    both_inf = (mx == np.inf) & (mn == np.inf)  # atan2(inf, inf) = pi/4 + atan(0)
    big = (mn > _T3P8 * mx) | both_inf
    h = 0.5 if mx > 1.0 else 1.0
    # every value computed, then selected (a branch with work in it stops the vectorizer)
    mnh = mn * h
    mxh = mx * h
    num_b = mnh - mxh
    den_b = mnh + mxh
    # 0/0 (zeros) and x/inf (infinities: then atan = 0, plus pi/4 for inf/inf)
    # read as 0/1, so that signed zeros and infinities need no branch of their own
    zero_or_inf = (mx == 0.0) | (mx == np.inf)
    num = num_b if big else mn
    num = 0.0 if zero_or_inf else num
    den = den_b if big else mx
    den = 1.0 if zero_or_inf else den
    inv = 1.0 / den
    u = num * inv
    # u + u_lo = num / den to twice the precision (r is the exact residual of
    # u): the division's error is carried into the result. (The rounding of
    # den = mn + mx is not: |u| < 0.2 there, so it is 0.13 ulp of the result,
    # and carrying it makes the loop too costly for LLVM to vectorize.)
    r = fma(-u, den, num)
    z = u * u
    p = (((_AP0 * z + _AP1) * z + _AP2) * z + _AP3) * z + _AP4
    qq = ((((z + _AQ0) * z + _AQ1) * z + _AQ2) * z + _AQ3) * z + _AQ4
    # atan(u + u_lo) = atan(u) + u_lo / (1 + u^2), with u_lo = r / den
    # two divisions in all (1/den and P/Q): a third tips LLVM's cost model to scalar code
    corr = (r * inv) * (1.0 - z + z * z)  # 1/(1 + z) to 9% of a 1e-16 correction
    a = u + (u * (z * p / qq) + corr)
    xneg = np.copysign(1.0, x) < 0.0
    # result = m pi/4 + sgn a: m = b, 2 - b, 4 - b, 2 + b (b = 1 for the pi/4
    # offset) for the four (swap, xneg) cases, as arithmetic: nested selects
    # stop the vectorizer
    b = 1.0 if big else 0.0
    neg = swap != xneg
    c1 = 2.0 if swap else 0.0
    c2 = 4.0 if xneg else 0.0
    m = c1 + c2 * (1.0 - 0.5 * c1) + (-b if neg else b)
    bh = _PIO4 * m  # exact: m pi/4 for m = 0, 1, 2, 4; 3 pi/4 rounds once
    bl = _PIO4_LO * m
    bl = bl + fma(m, _PIO4, -bh)  # the rounding of 3 pi/4, exact (0 otherwise)
    res = bh + (bl + (-a if neg else a))
    res = np.copysign(res, y)
    return (x + y) if (x != x or y != y) else res


# ---------------------------------------------------------------- float32

_MAGIC32 = _f32(12582912.0)  # 1.5 * 2**23
_TWO_OVER_PI32 = _f32(0.63661975)
_P1_32 = _f32(1.5707964)
_P2_32 = _f32(-4.371139e-08)
_P3_32 = _f32(-1.7151245e-15)
# Cephes sinf.c / cosf.c, |r| <= pi/4
_SF1 = _f32(-1.9515295891e-4)
_SF2 = _f32(8.3321608736e-3)
_SF3 = _f32(-1.6666654611e-1)
_CF1 = _f32(2.443315711809948e-5)
_CF2 = _f32(-1.388731625493765e-3)
_CF3 = _f32(4.166664568298827e-2)
_HALF32 = _f32(0.5)
_ONE32 = _f32(1.0)
_ZERO32 = _f32(0.0)
_TWO32 = _f32(2.0)
_THREE32 = _f32(3.0)
_FOUR32 = _f32(4.0)
_QUARTER32 = _f32(0.25)
_INF32 = _f32(np.inf)
_TINY32 = _f32(2.0**-12)


def _sincos32(x):
    k = (x * _TWO_OVER_PI32 + _MAGIC32) - _MAGIC32
    r = fma(-k, _P1_32, x)  # exact
    r = fma(-k, _P2_32, r)
    r = fma(-k, _P3_32, r)
    z = r * r
    s = ((_SF1 * z + _SF2) * z + _SF3) * z * r + r
    co = ((_CF1 * z + _CF2) * z + _CF3) * z * z - _HALF32 * z + _ONE32
    q = k - _FOUR32 * np.floor(_QUARTER32 * k)
    odd = q == _ONE32 or q == _THREE32
    sn = co if odd else s
    cn = s if odd else co
    sn = -sn if q >= _TWO32 else sn
    cn = -cn if (q == _ONE32 or q == _TWO32) else cn
    sn = x if abs(x) < _TINY32 else sn
    return sn, cn


# Cephes atanf.c, |t| <= tan(pi/8)
_AF0 = _f32(8.05374449538e-2)
_AF1 = _f32(-1.38776856032e-1)
_AF2 = _f32(1.99777106478e-1)
_AF3 = _f32(-3.33329491539e-1)
_T1P8_32 = _f32(0.41421357)
_PIO4_32 = _f32(0.7853982)
_PIO4_LO32 = _f32(-2.1855694e-08)
_PIO2_32 = _f32(1.5707964)
_PIO2_LO32 = _f32(-4.371139e-08)
_PI_32 = _f32(3.1415927)
_PI_LO32 = _f32(-8.742278e-08)


def _atan2_32(y, x):
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    mx = ay if swap else ax
    mn = ax if swap else ay
    both_inf = mx == _INF32 and mn == _INF32
    t = mn / mx
    t = _ZERO32 if mx == _ZERO32 else t
    t = _ONE32 if both_inf else t
    big = t > _T1P8_32
    h = _HALF32 if mx > _ONE32 else _ONE32
    ub = (mn * h - mx * h) / (mn * h + mx * h)
    ub = _ZERO32 if both_inf else ub
    u = ub if big else t
    z = u * u
    a = (((_AF0 * z + _AF1) * z + _AF2) * z + _AF3) * z * u + u
    xneg = np.copysign(_ONE32, x) < _ZERO32
    b = _ONE32 if big else _ZERO32
    neg = swap != xneg
    c1 = _TWO32 if swap else _ZERO32
    c2 = _FOUR32 if xneg else _ZERO32
    m = c1 + c2 * (_ONE32 - _HALF32 * c1) + (-b if neg else b)
    bh = _PIO4_32 * m
    bl = _PIO4_LO32 * m
    bl = bl + fma(m, _PIO4_32, -bh)
    r = bh + (bl + (-a if neg else a))
    r = np.copysign(r, y)
    return (x + y) if (x != x or y != y) else r


# ---------------------------------------------------------------- generic front ends


def _pick(f32, f64):
    def select(*args):
        if all(a == types.float32 for a in args):
            return f32
        if all(isinstance(a, types.Float) for a in args):
            return f64
        return None

    return select


def sincos(x):
    """``(sin(x), cos(x))``; within 1 ulp for ``|x| <= FAST_MAX``."""
    raise NotImplementedError("compiled only")


def atan2(y, x):
    """C99 ``atan2(y, x)`` in (-pi, pi], within 2 ulp."""
    raise NotImplementedError("compiled only")


def like(x, value):
    """The number ``value`` in the float type of ``x`` (a constant after compilation)."""
    raise NotImplementedError("compiled only")


def by_type(x, v64, v32):
    """``v64`` when ``x`` is a float64, ``np.float32(v32)`` when it is a float32."""
    raise NotImplementedError("compiled only")


def elem(a, value):
    """The number ``value`` in the element type of the array ``a``."""
    raise NotImplementedError("compiled only")


def inv_scale(m):
    """A power of two ``g`` with ``m g`` in [2, 4) for normal ``m > 0``, vectorizable.

    What ``ldexp(1, -frexp(m)[1])`` gives up to a factor 2, from the exponent
    bits instead of a libm call. Subnormal ``m`` get the largest power of two
    (``m g >= 2**-51``, or ``2**-22`` in float32), 0 gets 1, inf and NaN get 0.
    """
    raise NotImplementedError("compiled only")


def needs_libm(x):
    """True where :func:`sincos` is outside its fast range (``|x| > FAST_MAX``, inf or NaN)."""
    raise NotImplementedError("compiled only")


@overload(sincos, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_sincos(x):
    return _pick(_sincos32, _sincos64)(x)


@overload(atan2, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_atan2(y, x):
    return _pick(_atan2_32, _atan2_64)(y, x)


@overload(like, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_like(x, value):
    if x == types.float32:
        return lambda x, value: np.float32(value)
    return lambda x, value: np.float64(value)


@overload(by_type, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_by_type(x, v64, v32):
    if x == types.float32:
        return lambda x, v64, v32: np.float32(v32)
    return lambda x, v64, v32: np.float64(v64)


@overload(elem, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_elem(a, value):
    if a.dtype == types.float32:
        return lambda a, value: np.float32(value)
    return lambda a, value: np.float64(value)


_I52 = np.int64(52)
_I2047 = np.int64(2047)
_I23 = np.int32(23)
_I255 = np.int32(255)


def _inv_scale64(m):
    e = (_bits(m) >> _I52) & _I2047
    g = _from_bits((_I2047 - e) << _I52)
    g = 2.0**1023 if e == 0 else g  # subnormal: the largest scale (m g >= 2**-51)
    return 1.0 if m == 0.0 else g


def _inv_scale32(m):
    e = (_bits(m) >> _I23) & _I255
    g = _from_bits(np.int32((_I255 - e) << _I23))  # Numba widens int32 arithmetic
    g = _f32(2.0**127) if e == 0 else g
    return _ONE32 if m == _ZERO32 else g


@overload(inv_scale, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_inv_scale(m):
    return _pick(_inv_scale32, _inv_scale64)(m)


def libm_sincos(x):
    """``(sin(x), cos(x))`` from libm, in the type of ``x`` (the rare path)."""
    raise NotImplementedError("compiled only")


@overload(libm_sincos, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_libm_sincos(x):
    if x == types.float32:
        return lambda x: (np.float32(np.sin(np.float64(x))), np.float32(np.cos(np.float64(x))))
    return lambda x: (np.sin(x), np.cos(x))


_FAST_MAX32 = _f32(FAST_MAX32)


@overload(needs_libm, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_needs_libm(x):
    if x == types.float32:
        return lambda x: not abs(x) <= _FAST_MAX32
    return lambda x: not abs(x) <= FAST_MAX


def _asin32(x):
    return atan2(x, np.sqrt((_ONE32 - x) * (_ONE32 + x)))


def _asin64(x):
    return atan2(x, np.sqrt((1.0 - x) * (1.0 + x)))


def _acos32(x):
    return atan2(np.sqrt((_ONE32 - x) * (_ONE32 + x)), x)


def _acos64(x):
    return atan2(np.sqrt((1.0 - x) * (1.0 + x)), x)


def asin(x):
    """``asin(x)`` as ``atan2(x, sqrt((1 - x)(1 + x)))``: NaN outside [-1, 1]."""
    raise NotImplementedError("compiled only")


def acos(x):
    """``acos(x)`` as ``atan2(sqrt((1 - x)(1 + x)), x)``: NaN outside [-1, 1]."""
    raise NotImplementedError("compiled only")


@overload(asin, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_asin(x):
    return _pick(_asin32, _asin64)(x)


@overload(acos, jit_options=OPTIONS)  # type: ignore[arg-type]  # (OPTIONS)
def _ov_acos(x):
    return _pick(_acos32, _acos64)(x)
