"""Compiled counter-based Gaussian noise: Philox4x64-10 bits, ziggurat normals.

Every rank rebuilds every perturbation of every generation (the shared-seed strategy), so drawing
them is on the hot path. This draws them in compiled code, and accumulates the weighted sum of
the perturbations (the ES gradient) while drawing, without storing them.

- Bits: Philox4x64-10 (Salmon, Moraes, Dror and Shaw 2011, "Parallel random numbers: as easy as
  1, 2, 3"), the same stream as numpy's ``np.random.Philox`` for the same key and counter (the
  counter is incremented before each block), checked against numpy in the tests.
- Normals: the 256-layer ziggurat of Marsaglia and Tsang (2000), in the 64-bit form numpy uses
  (8 bits pick the layer, 1 the sign, 52 the magnitude); our own tables, built below from the
  layer equations, so the numbers are our own definition, not numpy's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_M0 = np.uint64(0xD2E7470EE14C6C93)
_M1 = np.uint64(0xCA5A826395121157)
_W0 = np.uint64(0x9E3779B97F4A7C15)
_W1 = np.uint64(0xBB67AE8584CAA73B)


@intrinsic
def _mulhilo(typingctx, a, b):
    """(high, low) 64-bit words of the 128-bit product a * b (one machine multiply)."""
    sig = types.UniTuple(types.uint64, 2)(types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        i64, i128 = ir.IntType(64), ir.IntType(128)
        product = builder.mul(builder.zext(args[0], i128), builder.zext(args[1], i128))
        high = builder.trunc(builder.lshr(product, ir.Constant(i128, 64)), i64)
        low = builder.trunc(product, i64)
        return context.make_tuple(builder, signature.return_type, [high, low])

    return sig, codegen


@njit(cache=True, inline="always")
def philox_block(c0, c1, c2, c3, k0, k1):
    """Philox4x64 with 10 rounds of counter (c0..c3) under key (k0, k1): four 64-bit words."""
    for r in range(10):
        hi0, lo0 = _mulhilo(_M0, c0)
        hi1, lo1 = _mulhilo(_M1, c2)
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
        if r < 9:
            k0 = k0 + _W0
            k1 = k1 + _W1
    return c0, c1, c2, c3


@njit(cache=True)
def philox_raw(k0, k1, c1, out):
    """Fill ``out`` (uint64) with the Philox stream of key (k0, k1) from counter (0, c1, 0, 0)."""
    c0 = np.uint64(0)
    one = np.uint64(1)
    n = out.shape[0]
    i = 0
    while i < n:
        c0 = c0 + one
        if c0 == 0:
            c1 = c1 + one
        w0, w1, w2, w3 = philox_block(c0, c1, np.uint64(0), np.uint64(0), k0, k1)
        for w in (w0, w1, w2, w3):
            if i < n:
                out[i] = w
                i += 1


def _ziggurat_tables(layers: int = 256, r: float = 3.6541528853610088, v: float = 0.00492867323399):
    """Marsaglia-Tsang ziggurat of the normal: ``layers`` strips of equal area ``v``.

    Edges x[0] > x[1] = r > x[2] > ... > x[layers] = 0: strip 0 is the base (width v / f(r), its
    part beyond r the tail), strip i > 0 the box [0, x[i]] x [f(x[i]), f(x[i+1])], with
    x[i+1] = f^-1(v / x[i] + f(x[i])), f(x) = exp(-x^2 / 2). A 52-bit magnitude m in strip i gives
    x = m * w[i]; below k[i] it lies under the curve for sure.
    """
    f = lambda x: math.exp(-0.5 * x * x)  # noqa: E731 (the unnormalised density)
    x = np.zeros(layers + 1)
    x[1] = r
    x[0] = v / f(r)
    for i in range(1, layers - 1):
        x[i + 1] = math.sqrt(-2.0 * math.log(v / x[i] + f(x[i])))
    x[layers] = 0.0
    m = 2.0**52
    k = np.array([int(x[i + 1] / x[i] * m) for i in range(layers)], dtype=np.uint64)
    w = x[:layers] / m
    density = np.array([f(xi) for xi in x])
    return k, w, density, r


class Ziggurat(NamedTuple):
    """The ziggurat tables (:func:`_ziggurat_tables`): per layer i the magnitude bound ``k[i]`` below which
    a draw is accepted at once, the width per magnitude unit ``w[i]``, the density at the edges ``f[i]``
    (257 values); ``r``, where the tail starts."""
    k: np.ndarray
    w: np.ndarray
    f: np.ndarray
    r: float


ZIG_K, ZIG_W, ZIG_F, ZIG_R = _ziggurat_tables()
#: the tables as the compiled normals take them (one object: no per-call packing)
ZIGGURAT = Ziggurat(ZIG_K, ZIG_W, ZIG_F, ZIG_R)
_INV_2_53 = 1.0 / 9007199254740992.0


@njit(cache=True)
def _fill_blocks(buf, start, c0, c1, key):
    """Write whole Philox blocks into buf[start:] after block counter (c0, c1), under ``key`` (k0, k1).

    Returns (end, c0, c1): buf[start:end] now holds the next words of the stream, in order.
    """
    k0, k1 = key[0], key[1]
    one = np.uint64(1)
    zero = np.uint64(0)
    i = start
    while i + 4 <= buf.shape[0]:
        c0 = c0 + one
        if c0 == zero:
            c1 = c1 + one
        w0, w1, w2, w3 = philox_block(c0, c1, zero, zero, k0, k1)
        buf[i] = w0
        buf[i + 1] = w1
        buf[i + 2] = w2
        buf[i + 3] = w3
        i += 4
    return i, c0, c1


@njit(cache=True)
def _normals_into(out, buf, key, c1, zig, weight, accumulate):
    """Standard normals of the stream of ``key`` (uint64 (2,): k0, k1) from counter (0, c1, 0, 0) into ``out``
    (or ``out += weight * z`` if ``accumulate``); ``zig``: the :class:`Ziggurat` tables.

    Words come from ``buf`` (scratch, at least 8 words), read strictly in stream order: the result
    does not depend on the buffer's size, and n normals are the first n of any longer draw.
    """
    zk, zw, zf, zr = zig.k, zig.w, zig.f, zig.r
    end, c0, c1 = _fill_blocks(buf, 0, np.uint64(0), c1, key)
    pos = 0
    for i in range(out.shape[0]):
        while True:
            if pos + 3 > end:  # rare: keep the unread words, append the next blocks of the stream
                kept = end - pos
                for j in range(kept):
                    buf[j] = buf[pos + j]
                end, c0, c1 = _fill_blocks(buf, kept, c0, c1, key)
                pos = 0
            r = buf[pos]
            pos += 1
            idx = np.int64(r & np.uint64(0xFF))
            r = r >> np.uint64(8)
            negative = (r & np.uint64(1)) != 0
            mag = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
            x = np.float64(mag) * zw[idx]
            if negative:
                x = -x
            if mag < zk[idx]:
                break
            if idx == 0:  # the tail beyond r (Marsaglia 1964)
                u1 = np.float64(buf[pos] >> np.uint64(11)) * _INV_2_53
                u2 = np.float64(buf[pos + 1] >> np.uint64(11)) * _INV_2_53
                pos += 2
                xx = -math.log1p(-u1) / zr
                yy = -math.log1p(-u2)
                if yy + yy > xx * xx:
                    x = -(zr + xx) if negative else zr + xx
                    break
            else:
                u = np.float64(buf[pos] >> np.uint64(11)) * _INV_2_53
                pos += 1
                if (zf[idx + 1] - zf[idx]) * u + zf[idx] < math.exp(-0.5 * x * x):
                    break
        if accumulate:
            out[i] += weight * x
        else:
            out[i] = x


def _buffer_words(n: int) -> int:
    """Scratch words for n normals: n plus room for the ~1% of draws that take more, in blocks of 4."""
    return 4 * ((n + n // 32 + 16) // 4 + 1)


@njit(cache=True)
def fill_normals(key, c1, out, buf, zig):
    """``out`` <- standard normals of the stream of ``key`` (uint64 (2,): k0, k1) from counter (0, c1, 0, 0)."""
    _normals_into(out, buf, key, c1, zig, 1.0, False)


@njit(cache=True)
def accumulate_weighted_normals(key, pairs, weights, out, buf, zig):
    """out[i] += weights[j] * eps_{pairs[j]}[i], pair by pair in the order given, eps drawn on the fly.

    Pair b's stream starts at counter (0, b, 0, 0); the sums are formed element by element in pair
    order, exactly as ``out += w * eps`` pair after pair would.
    """
    for j in range(pairs.shape[0]):
        _normals_into(out, buf, key, np.uint64(pairs[j]), zig, weights[j], True)


def normals(key: tuple[int, int], counter: int, n: int) -> np.ndarray:
    """n standard normals of the stream of Philox key ``key`` from counter (0, counter, 0, 0)."""
    out = np.empty(n)
    buf = np.empty(_buffer_words(n), dtype=np.uint64)
    fill_normals(np.array(key, dtype=np.uint64), np.uint64(counter), out, buf, ZIGGURAT)
    return out


#: Fixed-point scale of the exact (order-independent) noise sums: 2**-40 ~ 9e-13 resolution, room
#: for |sum| < 2**63 with |w eps| < 8 over up to 2**19 pairs.
QUANTUM_BITS = 40


@njit(cache=True)
def accumulate_quantized_normals(key, pairs, weights, out_int, buf, scale, zig):
    """out_int[i] += round(weights[j] * eps_{pairs[j]}[i] * scale) for every listed pair.

    Integer sums are exact, so partial sums formed on different ranks add up to the same total in
    any order: the gradient of the ``reduce`` noise mode does not depend on the number of ranks.
    """
    n = out_int.shape[0]
    tmp = np.empty(n)
    for j in range(pairs.shape[0]):
        _normals_into(tmp, buf, key, np.uint64(pairs[j]), zig, 1.0, False)
        w = weights[j]
        for i in range(n):
            out_int[i] += np.int64(math.floor(w * tmp[i] * scale + 0.5))


@njit(cache=True)
def fill_antithetic(key, pairs, pairs_below, centroid, noise_std, out_kn, buf, zig):
    """out_kn[2j] = c + sigma * eps_{pairs[j]}, out_kn[2j + 1] = c - sigma * eps_{pairs[j]}.

    The candidates of a rank's pairs in one compiled pass (the same operations, so the same
    numbers, as building them from :func:`fill_normals` in numpy). Returns -1, or, filling nothing,
    the position of the first pair id outside [0, pairs_below) (the check in the same call: a
    second compiled call before every chunk's candidates costs some 10 us cold after the kernel).
    """
    for j in range(pairs.shape[0]):
        if pairs[j] < 0 or pairs[j] >= pairs_below:
            return j
    for j in range(pairs.shape[0]):
        plus, minus = out_kn[2 * j], out_kn[2 * j + 1]
        _normals_into(plus, buf, key, np.uint64(pairs[j]), zig, 1.0, False)  # eps, for now
        for i in range(centroid.shape[0]):
            step = noise_std * plus[i]
            plus[i] = centroid[i] + step
            minus[i] = centroid[i] - step
    return -1
