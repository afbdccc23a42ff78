"""sin, cos and exp of our own, from + - * / and comparisons alone (docs/elementary.md).

The physics (:mod:`evoseed.envs.physics`), the readable networks (:mod:`evoseed.policies.networks`)
and every compiled kernel call these and nothing from libm, so an episode's numbers are the same in
plain Python, in scalar compiled code and in a SIMD lane: IEEE-754 + - * / round the same way
everywhere, while libm's results may differ between its scalar and vector versions and machines.
Nothing here branches on data (selects only), so a loop over lanes that calls them vectorises.

Method: Cody-Waite range reduction (x = k pi/2 + y, x = k ln 2 + r) with the rounding error of the
reduced argument carried along, minimax polynomials (tools/elementary_coefficients.py), and 2^k
built from exact products of powers of two. Measured accuracy against libm: docs/elementary.md
section 4 and tests/test_elementary.py.
"""

from __future__ import annotations

import math

from numba import njit

_fromhex = float.fromhex

#: Adding then subtracting 1.5 * 2^52 rounds a double of magnitude below 2^51 to the nearest integer.
_ROUNDER = 6755399441055744.0

# pi/2 in three parts: 33 bits, 33 bits, 53 bits (k * part is exact for the first two when |k| < 2^20).
_TWO_OVER_PI = _fromhex("0x1.45f306dc9c883p-1")
_PIO2_1 = _fromhex("0x1.921fb54400000p+0")
_PIO2_2 = _fromhex("0x1.0b4611a600000p-34")
_PIO2_3 = _fromhex("0x1.3198a2e037073p-69")
#: sin and cos hold for |x| <= TRIG_LIMIT (k * pi/2 then is exact to 2^-119 k); beyond, and for inf and nan,
#: they return nan. An angle this large is a simulation that blew up; the step fails on it either way.
TRIG_LIMIT = 2.0 ** 20 * _PIO2_1

# sin y = y + y^3 (S0 + z S1 + ... + z^5 S5), z = y^2, |y| <= pi/4 (relative error 2^-58)
_S0 = _fromhex("-0x1.5555555555548p-3")
_S1 = _fromhex("0x1.111111110f7d0p-7")
_S2 = _fromhex("-0x1.a01a019bfdf01p-13")
_S3 = _fromhex("0x1.71de3567d478bp-19")
_S4 = _fromhex("-0x1.ae5e5a9286589p-26")
_S5 = _fromhex("0x1.5d8fd1fa2271bp-33")
# cos y = 1 - z/2 + z^2 (C0 + z C1 + ... + z^5 C5) (relative error 2^-64)
_C0 = _fromhex("0x1.555555555554bp-5")
_C1 = _fromhex("-0x1.6c16c16c14f91p-10")
_C2 = _fromhex("0x1.a01a019c844f5p-16")
_C3 = _fromhex("-0x1.27e4f7eac4bd7p-22")
_C4 = _fromhex("0x1.1ee9d7b4e4735p-29")
_C5 = _fromhex("-0x1.8fa49a08829dep-37")

# ln 2 in two parts: 42 bits (k * part exact for |k| < 2^11), then the rest.
_INV_LN2 = _fromhex("0x1.71547652b82fep+0")
_LN2_HI = _fromhex("0x1.62e42fefa3800p-1")
_LN2_LO = _fromhex("0x1.ef35793c76730p-45")
# e^r = 1 + r + r^2 (E0 + r E1 + ... + r^9 E9), |r| <= ln2 / 2 (absolute error of the sum 2^-53, of e^r 2^-56)
_E0 = _fromhex("0x1.0000000000001p-1")
_E1 = _fromhex("0x1.5555555555558p-3")
_E2 = _fromhex("0x1.5555555553d67p-5")
_E3 = _fromhex("0x1.111111110f808p-7")
_E4 = _fromhex("0x1.6c16c1788a216p-10")
_E5 = _fromhex("0x1.a01a01b009ee8p-13")
_E6 = _fromhex("0x1.a019b913f2c96p-16")
_E7 = _fromhex("0x1.71ddf6ba5c741p-19")
_E8 = _fromhex("0x1.28917d37daf07p-22")
_E9 = _fromhex("0x1.af631ea030004p-26")
#: exp clamps its argument to [EXP_LOW, EXP_HIGH]: beyond, e^x is 0 or inf in double precision.
EXP_LOW, EXP_HIGH = -746.0, 710.0

# Each function is one flat body: numba inlines these into every caller (a loop over lanes must hold
# no call), and nested inlining made compiling the double-pole kernels several times slower.
_compile = njit(cache=True, error_model="numpy", inline="always")


@_compile
def sincos(x):
    """(sin x, cos x) from one range reduction; nan for |x| > TRIG_LIMIT and non-finite x.

    x = k pi/2 + y + yl, k the integer nearest x 2/pi, |y| <= pi/4 (about), yl the rounding error
    of y; then sin and cos of y + yl by their polynomials, swapped and negated by k mod 4.
    """
    k = (x * _TWO_OVER_PI + _ROUNDER) - _ROUNDER
    t = x - k * _PIO2_1  # exact: k * _PIO2_1 has at most 53 bits and t is near 0 (Sterbenz)
    w = k * _PIO2_2
    y0 = t - w
    d = ((t - y0) - w) - k * _PIO2_3  # the error of y0 (Fast2Sum), then the third part of pi/2
    y = y0 + d
    yl = (y0 - y) + d
    q = k - 4.0 * ((k * 0.25 - 0.375 + _ROUNDER) - _ROUNDER)  # k mod 4, in {0, 1, 2, 3}
    z = y * y
    # sin(y + yl) = y + (y^3 P(z) + yl cos y)
    p = _S0 + z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * _S5))))
    s = y + ((z * y) * p + yl * (1.0 - 0.5 * z))
    # cos(y + yl) = 1 - z/2 (its rounding error recovered) + z^2 Q(z) - y yl
    c = _C0 + z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * _C5))))
    half = 0.5 * z
    one_half = 1.0 - half
    c = one_half + (((1.0 - one_half) - half) + (z * z * c - y * yl))
    odd = q == 1.0 or q == 3.0
    sin_x = c if odd else s
    cos_x = s if odd else c
    sin_x = -sin_x if q >= 2.0 else sin_x
    cos_x = -cos_x if (q == 1.0 or q == 2.0) else cos_x
    inside = abs(x) <= TRIG_LIMIT
    return (sin_x if inside else math.nan), (cos_x if inside else math.nan)


@_compile
def sin(x):
    """sin x (see :func:`sincos`)."""
    return sincos(x)[0]


@_compile
def cos(x):
    """cos x (see :func:`sincos`)."""
    return sincos(x)[1]


#: :func:`exp_near` equals :func:`exp` for |x| <= NEAR_LIMIT: there k = round(x / ln 2) is within +-63.
NEAR_LIMIT = 44.0
#: :func:`exp_small` equals :func:`exp` for |x| <= SMALL_LIMIT: there k is within +-3.
SMALL_LIMIT = 2.4


@_compile
def _reduced_exp(x):
    """(k, e^(r + rl)) with x = k ln 2 + r + rl, |r| <= ln2 / 2: e^r by its polynomial with only the
    last sum rounding; e^x is then e^(r + rl) times 2^k."""
    k = (x * _INV_LN2 + _ROUNDER) - _ROUNDER
    hi = x - k * _LN2_HI  # exact
    lo = k * _LN2_LO
    r = hi - lo
    rl = (hi - r) - lo  # the rounding error of r
    p = _E0 + r * (_E1 + r * (_E2 + r * (_E3 + r * (_E4 + r * (_E5 + r * (_E6 + r * (_E7 + r * (_E8 + r * _E9))))))))
    one_r = 1.0 + r
    one_r_error = (1.0 - one_r) + r  # exact (Fast2Sum)
    return k, one_r + (one_r_error + (r * (r * p + rl) + rl))  # e^(r + rl) = e^r (1 + rl)


@_compile
def _times_power_of_two_below_64(s, t):
    """s 2^t for an integer 0 <= t < 64 (a double), one rung per bit of t, largest first: exact while
    every partial product stays a normal double."""
    s = s * (2.0 ** 32 if t >= 32.0 else 1.0)
    t = t - (32.0 if t >= 32.0 else 0.0)
    s = s * (65536.0 if t >= 16.0 else 1.0)
    t = t - (16.0 if t >= 16.0 else 0.0)
    s = s * (256.0 if t >= 8.0 else 1.0)
    t = t - (8.0 if t >= 8.0 else 0.0)
    return _times_power_of_two_below_8(s, t)


@_compile
def _times_power_of_two_below_8(s, t):
    """s 2^t for an integer 0 <= t < 8, the last three rungs of :func:`_times_power_of_two_below_64`."""
    s = s * (16.0 if t >= 4.0 else 1.0)
    t = t - (4.0 if t >= 4.0 else 0.0)
    s = s * (4.0 if t >= 2.0 else 1.0)
    t = t - (2.0 if t >= 2.0 else 0.0)
    return s * (2.0 if t >= 1.0 else 1.0)


@_compile
def exp(x):
    """e^x: inf above about 709.78, 0 below about -745.13 (subnormal between), nan for nan.

    e^(r + rl) from :func:`_reduced_exp`, then times 2^k, built exactly from powers of two (no bit
    manipulation: + - * / only).
    """
    x = EXP_HIGH if x > EXP_HIGH else x
    x = EXP_LOW if x < EXP_LOW else x
    k, e_r = _reduced_exp(x)
    # 2^k = 2^h 2^(k - h), h = round(k / 2), k - h in {h - 1, h, h + 1}: both factors are normal, so
    # only the last product rounds (into the subnormals, or to inf). 2^h = 2^-1022 times 2^b for each
    # bit b of h + 1022 (2^1024 as 2^512 twice), largest first: every partial product is a normal
    # power of two, so none rounds. Each rung selects between a value and 1 or 0 (a SIMD blend).
    h = (k * 0.5 + _ROUNDER) - _ROUNDER
    t = h + 1022.0
    f = 2.0 ** 512 if t >= 1024.0 else 1.0
    s = ((2.0 ** -1022) * f) * f
    t = t - (1024.0 if t >= 1024.0 else 0.0)
    s = s * (2.0 ** 512 if t >= 512.0 else 1.0)
    t = t - (512.0 if t >= 512.0 else 0.0)
    s = s * (2.0 ** 256 if t >= 256.0 else 1.0)
    t = t - (256.0 if t >= 256.0 else 0.0)
    s = s * (2.0 ** 128 if t >= 128.0 else 1.0)
    t = t - (128.0 if t >= 128.0 else 0.0)
    s = s * (2.0 ** 64 if t >= 64.0 else 1.0)
    t = t - (64.0 if t >= 64.0 else 0.0)
    s = _times_power_of_two_below_64(s, t)
    odd = k - 2.0 * h
    return (e_r * s) * (s * (2.0 if odd > 0.0 else (0.5 if odd < 0.0 else 1.0)))


@_compile
def exp_near(x):
    """e^x for |x| <= NEAR_LIMIT, the same double as :func:`exp` (the same reduction and polynomial;
    2^k, |k| <= 63, from 7 rungs instead of 13, the costliest part of exp in a SIMD lane). Outside
    that range the result is meaningless: callers clamp the argument where that cannot change their
    result, or take :func:`exp` (policies/lanes.py)."""
    k, e_r = _reduced_exp(x)
    t = k + 64.0  # 1 .. 127: 2^k = 2^-64 times 2^b for each bit b of t
    s = (2.0 ** -64) * (2.0 ** 64 if t >= 64.0 else 1.0)
    t = t - (64.0 if t >= 64.0 else 0.0)
    return e_r * _times_power_of_two_below_64(s, t)


@_compile
def exp_small(x):
    """e^x for |x| <= SMALL_LIMIT, the same double as :func:`exp` (the same reduction and polynomial;
    2^k, |k| <= 3, from 3 rungs instead of 13): the range where the double pole's gate sums lie almost
    always. Outside it the result is meaningless (policies/lanes.py checks its lanes first)."""
    k, e_r = _reduced_exp(x)
    return e_r * _times_power_of_two_below_8(2.0 ** -4, k + 4.0)  # k + 4: 1 .. 7
